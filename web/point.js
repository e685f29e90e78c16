// One point: its inputs, status, metrics, phase planes and spectrum.
"use strict";

const sweep = clp.param("sweep"), index = clp.param("index");
clp.header(`Point ${index}`);
document.getElementById("back").href = "/sweep?id=" + encodeURIComponent(sweep);

function kv(table, rows) {
  const body = clp.clear(table.querySelector("tbody"));
  for (const [k, v] of rows) {
    body.appendChild(clp.el("tr", {}, clp.el("th", {}, k), clp.el("td", {}, v)));
  }
}

// The decimated (q, qd) curve of a joint, drawn as a line on a canvas.
function phasePlane(container, q, qd, title) {
  const figure = clp.el("figure", {class: "heatmap"}, clp.el("figcaption", {}, title));
  const width = 340, height = 300, pad = 30;
  const canvas = clp.el("canvas", {width: String(width), height: String(height)});
  figure.appendChild(canvas);
  container.appendChild(figure);
  const xs = q.map(clp.num), ys = qd.map(clp.num);
  const finite = (v) => v !== null && Number.isFinite(v);
  const xmin = Math.min(...xs.filter(finite)), xmax = Math.max(...xs.filter(finite));
  const ymin = Math.min(...ys.filter(finite)), ymax = Math.max(...ys.filter(finite));
  const ctx = canvas.getContext("2d");
  ctx.fillStyle = "#fff";
  ctx.fillRect(0, 0, width, height);
  ctx.strokeStyle = "#1f77b4";
  ctx.lineWidth = 0.6;
  ctx.beginPath();
  const sx = (v) => pad + (v - xmin) / ((xmax - xmin) || 1) * (width - 2 * pad);
  const sy = (v) => height - pad - (v - ymin) / ((ymax - ymin) || 1) * (height - 2 * pad);
  let started = false;
  for (let i = 0; i < xs.length; i++) {
    if (!finite(xs[i]) || !finite(ys[i])) { started = false; continue; }
    if (started) ctx.lineTo(sx(xs[i]), sy(ys[i])); else ctx.moveTo(sx(xs[i]), sy(ys[i]));
    started = true;
  }
  ctx.stroke();
  ctx.fillStyle = "#333";
  ctx.font = "11px sans-serif";
  ctx.fillText(`q ${clp.fmt(xmin)} … ${clp.fmt(xmax)} rad`, pad, height - 8);
  ctx.save();
  ctx.translate(11, height - pad);
  ctx.rotate(-Math.PI / 2);
  ctx.fillText(`q̇ ${clp.fmt(ymin)} … ${clp.fmt(ymax)} rad/s`, 0, 0);
  ctx.restore();
  canvas.dataset.points = String(xs.length);
}

clp.every(3000, async () => {
  const detail = (await clp.api("/api/v1/sweeps/" + encodeURIComponent(sweep))).body;
  const {body: p, changed} = await clp.api(
      `/api/v1/sweeps/${encodeURIComponent(sweep)}/points/${encodeURIComponent(index)}`);
  if (!changed) return;
  const c = p.coordinates, r = p.result;
  const status = clp.shortState(r.status);
  document.getElementById("title").textContent =
      `Point ${c.index} of sweep ${detail.status.sweep_id}: ${detail.status.name}`;
  document.getElementById("status").textContent =
      status + (r.error ? ": " + r.error : "") + (r.dim_l_reason ? " (dim_L: " + r.dim_l_reason +
                                                                   ")" : "");
  const spec = detail.spec;
  kv(document.getElementById("inputs"), [
    ["robot", `${c.robot} joints (#${c.robot_index})`],
    ["resolver", `${String(c.resolver).replace("RESOLVER_", "")} (#${c.resolver_index})`],
    ["r (m)", clp.fmt(c.r, 6)], ["rho (m)", clp.fmt(c.rho, 6)], ["w0 (rad/s)", clp.fmt(c.w0, 6)],
    ["dt (s)", clp.fmt(spec.dt === undefined ? 0.001 : spec.dt)],
    ["cycles", clp.fmt(spec.cycles === undefined ? 500 : spec.cycles)],
    ["key", r.key], ["engine", r.engine_version || "–"]]);
  kv(document.getElementById("metrics"), [
    ["dim_L", clp.fmt(r.dim_l) + (r.dim_l_min !== undefined ? ` (blocks ${clp.fmt(r.dim_l_min)}` +
                                   ` … ${clp.fmt(r.dim_l_max)})` : "")],
    ["lambda1, lambda2", `${clp.fmt(r.lambda1)}, ${clp.fmt(r.lambda2)}`],
    ["regime", String(r.regime || "").replace("REGIME_", "")],
    ["transient cycles", clp.fmt(r.transient_cycles)],
    ["tracking error max (m)", clp.fmt(r.tracking_error_max)],
    ["mu min / mean / max", `${clp.fmt(r.mu_min)} / ${clp.fmt(r.mu_mean)} / ${clp.fmt(r.mu_max)}`],
    ["drift norm", clp.fmt(r.drift_norm)], ["stop time (s)", clp.fmt(r.stop_time)]]);
  const joints = clp.clear(document.querySelector("#joints tbody"));
  (r.joints || []).forEach((j, i) => {
    const fit = j.fit ? `k=${clp.fmt(j.fit.k)} a=${clp.fmt(j.fit.a)} b=${clp.fmt(j.fit.b)} ` +
                        `alpha=${clp.fmt(j.fit.alpha)} rms=${clp.fmt(j.fit.rms_db)} dB`
                      : (j.fit_error || "–");
    joints.appendChild(clp.el("tr", {}, clp.el("td", {}, "q" + (i + 1)),
        clp.el("td", {class: "num"}, clp.fmt(j.dim_c)),
        clp.el("td", {class: "num"}, clp.fmt(j.dim_c_stderr)),
        clp.el("td", {class: "num"}, clp.fmt(j.dim_c_r2)),
        clp.el("td", {class: "num"}, clp.fmt(j.drift)), clp.el("td", {class: "num"}, clp.fmt(j.dc)),
        clp.el("td", {}, fit)));
  });
  const phase = clp.clear(document.getElementById("phase"));
  (r.joints || []).forEach((j, i) => {
    if (j.has_phase_plane && j.phase_q.length) phasePlane(phase, j.phase_q, j.phase_qd, "q" + (i + 1));
  });
  if (!phase.childNodes.length) phase.appendChild(clp.el("p", {class: "note"}, "no phase plane"));

  const container = clp.clear(document.getElementById("spectrum"));
  const withSpectrum = (r.joints || []).filter((j) => j.has_spectrum && j.spectrum_ratio.length);
  if (!withSpectrum.length) {
    container.appendChild(clp.el("p", {class: "note"}, "no spectrum"));
    return;
  }
  const ratio = withSpectrum[0].spectrum_ratio.map(clp.num);
  const data = [ratio];
  const series = [{label: "w/w0"}];
  (r.joints || []).forEach((j, i) => {
    if (!j.has_spectrum || j.spectrum_ratio.length !== ratio.length) return;
    // Log scale: a zero or non-finite magnitude is a gap.
    data.push(j.spectrum_magnitude.map((v) => { const n = clp.num(v); return n > 0 ? n : null; }));
    series.push({label: "|X_" + (i + 1) + "|", stroke: clp.palette[i % clp.palette.length],
                 width: 1});
  });
  new uPlot({width: Math.min(1100, container.clientWidth || 900), height: 320,
             scales: {x: {time: false}, y: {distr: 3}}, series,
             axes: [{label: "w/w0"},
                    {label: "|X|", size: 60,
                     values: (u, splits) => splits.map((v) => (v ? v.toExponential(0) : ""))}]},
            data, container);
  container.dataset.points = String(ratio.length);
});
