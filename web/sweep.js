// One sweep: a metric against an axis (one curve per robot, and per joint
// when asked), the other axes fixed by selectors; holes as gaps (null,
// never 0), error bars where the metric has an uncertainty, r_s marked; the
// map over two axes with its completeness mask; the regime map (the
// triangulation, the points by regime, the boundary and its uncertainty);
// the spectrum; the fits; a CSV of what the curve shows. Redrawn whenever
// the sweep's counts change.
"use strict";

const sweepId = clp.param("id");
const base = "/api/v1/sweeps/" + encodeURIComponent(sweepId);
// The grid's axes, and the optional ones where the sweep has them (its
// detail names them only then).
const baseAxes = ["robot", "resolver", "r", "rho", "w0"];
const optionalAxes = ["link_scale", "dls_lambda", "gp_gain"];
const mapAxes = ["r", "rho", "w0", "link_scale", "dls_lambda", "gp_gain"];
function gridAxes() { return baseAxes.concat(optionalAxes.filter((a) => detail.axes[a])); }
const units = {r: "m", rho: "m", w0: "rad/s", dls_lambda: "m", gp_gain: "dimensionless",
               link_scale: "dimensionless"};
let detail = null;        // /api/v1/sweeps/ID
let lastVersion = null;   // counts and state last drawn
let curvePlot = null;
let curveData = null;     // what the curve shows, for the CSV and the tests
let lastFits = 0, lastSpectrum = 0;

function option(select, value, label) {
  select.appendChild(clp.el("option", {value}, label));
}

function robotLabel(r) { return `${r.joints}R (#${r.index})`; }

function axisValues(axis) {
  const a = detail.axes;
  if (axis === "robot") return a.robot.map((r) => ({value: "#" + r.index, label: robotLabel(r)}));
  if (axis === "resolver") return a.resolver.map((r) => ({value: "#" + r.index, label: r.name}));
  return a[axis].map((v) => ({value: String(v), label: clp.fmt(v, 6)}));
}

function buildControls() {
  const metric = document.getElementById("metric");
  const keep = metric.value || "dim_c";
  clp.clear(metric);
  for (const m of detail.metrics) if (!m.spectrum) option(metric, m.name, m.name);
  metric.value = [...metric.options].some((o) => o.value === keep) ? keep : "dim_l";

  for (const id of ["x-axis", "map-x", "map-y"]) {
    const select = document.getElementById(id);
    const keepAxis = select.value;
    clp.clear(select);
    for (const axis of gridAxes()) option(select, axis, axis);
    select.value = keepAxis || (id === "map-y" ? "rho" : "r");
  }
  // The regime map's axes: the numbers, the first two of several values
  // by default (r and rho on most sweeps).
  const several = mapAxes.filter((a) => detail.axes[a] && detail.axes[a].length > 1);
  for (const [id, fallback] of [["rmap-x", several[0] || "r"], ["rmap-y", several[1] || "rho"]]) {
    const select = document.getElementById(id);
    const keepAxis = select.value;
    clp.clear(select);
    for (const axis of mapAxes) if (detail.axes[axis]) option(select, axis, axis);
    select.value = keepAxis || fallback;
  }

  const joint = document.getElementById("joint");
  const keepJoint = joint.value || "1";
  clp.clear(joint);
  const maxJoints = Math.max(1, ...detail.axes.robot.map((r) => r.joints));
  option(joint, "all", "every joint");
  for (let j = 1; j <= maxJoints; j++) option(joint, String(j), "q" + j);
  joint.value = keepJoint;

  const filters = clp.clear(document.getElementById("filters"));
  for (const axis of gridAxes()) {
    const values = axisValues(axis);
    const select = clp.el("select", {id: "filter-" + axis, dataset: {axis}});
    option(select, "", "all");
    for (const v of values) option(select, v.value, v.label);
    // One curve per robot by default; the other axes at their first value.
    const previous = sessionFilters[axis];
    if (previous !== undefined) select.value = previous;
    else if (axis !== "robot" && values.length > 1) select.value = values[0].value;
    select.addEventListener("change", () => {
      sessionFilters[axis] = select.value;
      redraw(true).catch((e) => clp.showError(e.message));
    });
    filters.appendChild(clp.el("label", {class: "filter", dataset: {axis}},
                               axis + (units[axis] ? ` (${units[axis]})` : "") + " ", select));
  }
  showFilters();
}
const sessionFilters = {};

// An axis plotted is not filtered: its selector is hidden.
function showFilters() {
  const x = document.getElementById("x-axis").value;
  for (const label of document.querySelectorAll("#filters label")) {
    label.hidden = label.dataset.axis === x;
  }
}

function filters(except) {
  const out = {};
  for (const select of document.querySelectorAll("#filters select")) {
    const axis = select.dataset.axis;
    if (except.includes(axis) || !select.value) continue;
    out[axis] = select.value;
  }
  return out;
}

function query(params) {
  return Object.entries(params).map(([k, v]) => encodeURIComponent(k) + "=" +
                                                encodeURIComponent(v)).join("&");
}

function seriesLabel(labels, joint) {
  const parts = [];
  for (const [k, v] of Object.entries(labels)) {
    if (k.startsWith("resolver.")) continue;
    parts.push(k === "robot" ? v + "R" : `${k}=${v}`);
  }
  if (joint) parts.push("q" + joint);
  return parts.join(" ") || "all";
}

// The surfaces behind the curve: one request, or one per robot and joint
// for "every joint" of a per-joint metric.
async function curveSurfaces(metric, x, joint, fixed) {
  const perJoint = detail.metrics.find((m) => m.name === metric).per_joint;
  if (!perJoint || joint !== "all") {
    const params = {metric, x, ...fixed};
    if (perJoint) params.joint = joint;
    const s = (await clp.api(base + "/surface?" + query(params))).body;
    return s.series.map((one) => ({...one, label: seriesLabel(one.labels, perJoint ? joint : 0)}));
  }
  const out = [];
  const robots = fixed.robot ? detail.axes.robot.filter((r) => "#" + r.index === fixed.robot)
                             : detail.axes.robot;
  for (const robot of robots) {
    for (let j = 1; j <= robot.joints; j++) {
      const params = {metric, x, ...fixed, robot: "#" + robot.index, joint: String(j)};
      const s = (await clp.api(base + "/surface?" + query(params))).body;
      for (const one of s.series) {
        out.push({...one, label: seriesLabel({robot: String(robot.joints), ...one.labels}, j)});
      }
    }
  }
  return out;
}

async function drawCurve() {
  const metric = document.getElementById("metric").value;
  const x = document.getElementById("x-axis").value;
  const joint = document.getElementById("joint").value;
  const series = await curveSurfaces(metric, x, joint, filters([x]));
  // One x array for all curves; a curve's cell missing at an x is null.
  const xs = [...new Set(series.flatMap((s) => s.x))].sort((a, b) => a - b);
  const at = new Map(xs.map((v, i) => [v, i]));
  const data = [xs];
  const bands = [];
  let points = 0, holes = 0;
  for (const s of series) {
    const ys = new Array(xs.length).fill(null);
    const lo = new Array(xs.length).fill(null), hi = new Array(xs.length).fill(null);
    const index = new Array(xs.length).fill(null);
    s.x.forEach((v, i) => {
      const k = at.get(v);
      ys[k] = s.values[i];
      if (s.lo) { lo[k] = s.lo[i]; hi[k] = s.hi[i]; }
      index[k] = s.points[i];
      if (s.values[i] === null) holes++; else points++;
    });
    data.push(ys);
    bands.push({lo: s.lo ? lo : null, hi: s.hi ? hi : null, index, label: s.label});
  }
  curveData = {metric, x, xs, series: bands.map((b, i) => ({...b, values: data[i + 1]})),
               boundaries: []};
  window.clpsweepCurve = curveData;
  const container = document.getElementById("curve");
  container.dataset.points = String(points);
  container.dataset.holes = String(holes);
  container.dataset.series = String(series.length);
  document.getElementById("curve-note").textContent =
      `${points} values, ${holes} holes (gaps: not computed yet, or not OK)` +
      (series.some((s) => s.lo) ? "; bars: " + (metric === "dim_c" ? "± standard error"
                                                                   : "range over the blocks") : "");

  const width = Math.min(1100, container.clientWidth || 900);
  const opts = {
    width, height: 380,
    scales: {x: {time: false}},
    axes: [{label: x + (units[x] ? ` (${units[x]})` : "")}, {label: metric}],
    series: [{label: x}].concat(series.map((s, i) => ({
      label: s.label, stroke: clp.palette[i % clp.palette.length], width: 2,
      points: {show: true, size: 5}, spanGaps: false}))),
    cursor: {focus: {prox: 30}},
    legend: {live: true},
    hooks: {draw: [(u) => drawBarsAndMarks(u, curveData)]},
  };
  if (curvePlot) curvePlot.destroy();
  clp.clear(container);
  curvePlot = new uPlot(opts, data, container);
  curvePlot.over.addEventListener("click", () => openNearest(curvePlot, curveData));
  container.dataset.drawn = String(Date.now());
  // For docs/BENCHMARKS.md: ms from the navigation's start to the first plot.
  if (window.clpsweepFirstPlotMs === undefined) window.clpsweepFirstPlotMs = performance.now();
  await drawBoundaries(x);
}

// r_s, once the curve is up: listed under it and marked on it when the
// axis is r.
async function drawBoundaries(x) {
  let boundaries = [];
  if (x === "r") {
    try {
      boundaries = (await clp.api(base + "/boundaries?" + query(filters(["r", "robot"])))).body
          .boundaries;
    } catch (e) {
      boundaries = [];
    }
  }
  curveData.boundaries = boundaries;
  const list = clp.clear(document.getElementById("boundaries"));
  for (const b of boundaries) {
    list.appendChild(clp.el("li", {}, b.r_s !== undefined
        ? `${b.joints}R (#${b.robot_index}): r_s = ${clp.fmt(b.r_s, 5)} m, bracket ` +
          `[${clp.fmt(b.lo, 5)}, ${clp.fmt(b.hi, 5)}] m, significance ${clp.fmt(b.significance, 3)}`
        : `${b.joints}R (#${b.robot_index}): no r_s (${b.reason})`));
  }
  if (curvePlot) curvePlot.redraw(false, false);
}

// Error bars (lo..hi at each x) and r_s as dashed vertical lines.
function drawBarsAndMarks(u, shown) {
  const ctx = u.ctx;
  ctx.save();
  shown.series.forEach((s, i) => {
    if (!s.lo) return;
    ctx.strokeStyle = clp.palette[i % clp.palette.length];
    ctx.lineWidth = 1.5;
    for (let k = 0; k < shown.xs.length; k++) {
      if (s.lo[k] === null || s.hi[k] === null || s.values[k] === null) continue;
      const px = u.valToPos(shown.xs[k], "x", true);
      const y1 = u.valToPos(s.lo[k], "y", true), y2 = u.valToPos(s.hi[k], "y", true);
      ctx.beginPath();
      ctx.moveTo(px, y1); ctx.lineTo(px, y2);
      ctx.moveTo(px - 3, y1); ctx.lineTo(px + 3, y1);
      ctx.moveTo(px - 3, y2); ctx.lineTo(px + 3, y2);
      ctx.stroke();
    }
  });
  ctx.setLineDash([6, 4]);
  ctx.fillStyle = "#333";
  ctx.font = "12px sans-serif";
  for (const b of shown.boundaries) {
    if (b.r_s === undefined) continue;
    const px = u.valToPos(b.r_s, "x", true);
    ctx.strokeStyle = "#555";
    ctx.beginPath();
    ctx.moveTo(px, u.bbox.top); ctx.lineTo(px, u.bbox.top + u.bbox.height);
    ctx.stroke();
    ctx.fillText(`r_s ${b.joints}R`, px + 4, u.bbox.top + 14);
  }
  ctx.restore();
}

function openPoint(index) {
  if (index === null || index === undefined) return;
  window.location.assign(`/point?sweep=${encodeURIComponent(sweepId)}&index=${index}`);
}

// A click on the plot opens the point of the curve nearest the cursor.
function openNearest(u, shown) {
  const k = u.cursor.idx;
  if (k === null || k === undefined) return;
  let best = null, bestDistance = Infinity;
  shown.series.forEach((s, i) => {
    if (s.index[k] === null) return;
    const v = s.values[k];
    const y = v === null ? u.bbox.height / 2 : u.valToPos(v, "y");
    const d = Math.abs(y - u.cursor.top);
    if (d < bestDistance) { bestDistance = d; best = s.index[k]; }
  });
  openPoint(best);
}

async function drawMaps() {
  const metric = document.getElementById("metric").value;
  const x = document.getElementById("map-x").value, y = document.getElementById("map-y").value;
  const container = clp.clear(document.getElementById("map"));
  if (x === y) {
    container.appendChild(clp.el("p", {class: "note"}, "choose two different axes"));
    return;
  }
  const params = {metric, x, y, ...filters([x, y])};
  const perJoint = detail.metrics.find((m) => m.name === metric).per_joint;
  const joint = document.getElementById("joint").value;
  if (perJoint) params.joint = joint === "all" ? "1" : joint;
  const s = (await clp.api(base + "/surface?" + query(params))).body;
  for (const one of s.series) {
    drawHeatmap(container, one, {
      xLabel: x, yLabel: y, title: `${metric}: ${seriesLabel(one.labels, perJoint ? params.joint : 0)}`,
      onCell: (cell) => openPoint(one.points[cell])});
  }
}

// The regime map of each robot (GET .../map), the other axes fixed by the
// selectors above.
async function drawRegimeMaps() {
  const container = document.getElementById("rmap");
  const x = document.getElementById("rmap-x").value, y = document.getElementById("rmap-y").value;
  const colour = document.getElementById("rmap-colour").value;
  const levelText = document.getElementById("rmap-level").value.trim();
  const metric = colour === "metric" ? document.getElementById("metric").value : "regime";
  const params = {x, y, metric, ...filters([x, y, "robot"])};
  if (colour === "chaotic") params.chaotic = "1";
  if (colour === "metric" && levelText) params.level = levelText;
  const perJoint = detail.metrics.find((m) => m.name === metric).per_joint;
  const joint = document.getElementById("joint").value;
  if (perJoint) params.joint = joint === "all" ? "1" : joint;
  const robot = document.querySelector("#filters select[data-axis=robot]");
  if (robot && robot.value.startsWith("#")) params.robot = robot.value.slice(1);
  let maps;
  try {
    maps = (await clp.api(base + "/map?" + query(params))).body.maps;
  } catch (e) {
    clp.clear(container).appendChild(clp.el("p", {class: "note", id: "rmap-reason"},
                                            "no map: " + e.message));
    return;
  }
  clp.clear(container);
  const what = colour === "chaotic" ? "CHAOTIC or not" : colour === "regime" ? "regime"
      : metric + (params.level !== undefined ? ` against the level ${params.level}` : "");
  for (const map of maps) {
    regimeMap.draw(container, map, {
      title: `${map.joints}R (#${map.robot_index}): ${what} over ${regimeMap.axisLabel(x)} and ` +
             `${regimeMap.axisLabel(y)}`,
      onPoint: (p) => openPoint(p.index)});
  }
}

async function drawSpectrum() {
  const container = clp.clear(document.getElementById("spectrum"));
  const analyses = detail.spec.analyses || [];
  if (analyses.length && !analyses.includes("ANALYSIS_SPECTRUM")) {
    container.appendChild(clp.el("p", {class: "note"}, "this sweep computes no spectrum"));
    return;
  }
  let x = document.getElementById("x-axis").value;
  const joint = document.getElementById("joint").value;
  const params = {metric: "spectrum", x, y: "w_over_w0", joint: joint === "all" ? "1" : joint,
                  ...filters([x])};
  let s;
  try {
    s = (await clp.api(base + "/surface?" + query(params))).body;
  } catch (e) {
    container.appendChild(clp.el("p", {class: "note"}, e.message));
    return;
  }
  for (const one of s.series) {
    if (!one.y.length) continue;
    drawHeatmap(container, one, {
      xLabel: x, yLabel: "w/w0", log: true,
      title: `|X| (log10), joint ${params.joint}: ${seriesLabel(one.labels, 0)}`,
      onCell: (cell) => openPoint(one.points[cell])});
  }
  if (!container.childNodes.length) {
    container.appendChild(clp.el("p", {class: "note"}, "no spectrum yet"));
  }
}

async function drawFits() {
  const rows = clp.clear(document.querySelector("#fits tbody"));
  const data = (await clp.api(base + "/fits")).body;
  const shown = data.rows.slice(0, 500);
  document.getElementById("fits-note").textContent = data.rows.length > shown.length
      ? `the first ${shown.length} of ${data.rows.length} rows; all of them: clpsweep table ` +
        sweepId : `${data.rows.length} rows`;
  const skip = new Set(["robot_index", "resolver_index", "index"]);
  for (const r of shown) {
    const params = Object.entries(r.params || {}).filter(([k]) => !skip.has(k))
        .map(([k, v]) => `${k}=${clp.fmt(v, 4)}`).join(", ");
    const index = r.params && r.params.index !== undefined ? r.params.index : null;
    rows.appendChild(clp.el("tr", {},
        clp.el("td", {}, r.kind), clp.el("td", {}, String(r.robot) + "R"),
        clp.el("td", {}, "q" + r.joint), clp.el("td", {class: "num"}, clp.fmt(r.r)),
        clp.el("td", {class: "num"}, clp.fmt(r.rho)), clp.el("td", {}, params),
        clp.el("td", {class: "error-text"}, r.error || ""),
        clp.el("td", {}, index === null ? "" : clp.el("a", {
          href: `/point?sweep=${encodeURIComponent(sweepId)}&index=${index}`}, "#" + index))));
  }
}

function csvField(v) {
  const text = v === null || v === undefined ? "" : String(v);
  return /[",\n\r]/.test(text) ? '"' + text.replace(/"/g, '""') + '"' : text;
}

document.getElementById("csv").addEventListener("click", () => {
  if (!curveData) return;
  const header = [curveData.x];
  for (const s of curveData.series) {
    header.push(s.label);
    if (s.lo) header.push(s.label + " lo", s.label + " hi");
  }
  const lines = [header.map(csvField).join(",")];
  curveData.xs.forEach((xv, k) => {
    const row = [xv];
    for (const s of curveData.series) {
      row.push(s.values[k]);
      if (s.lo) row.push(s.lo[k], s.hi[k]);
    }
    lines.push(row.map(csvField).join(","));
  });
  clp.download(`sweep${sweepId}-${curveData.metric}-${curveData.x}.csv`, lines.join("\n") + "\n",
               "text/csv");
});

// The spectrum reads every point's arrays: while the sweep runs it is
// redrawn at most every 10 s (and at once when asked for, or at the end).
async function redraw(all) {
  showFilters();
  await drawCurve();
  await drawMaps();
  await drawRegimeMaps();
  if (all || Date.now() - lastSpectrum > 10000) {
    lastSpectrum = Date.now();
    await drawSpectrum();
  }
}

for (const id of ["metric", "x-axis", "joint", "map-x", "map-y", "rmap-x", "rmap-y", "rmap-colour",
                  "rmap-level"]) {
  document.getElementById(id).addEventListener("change", () => redraw(true).catch(
      (e) => clp.showError(e.message)));
}

clp.header("Sweep " + sweepId);
clp.every(2000, async () => {
  const status = (await clp.api(base + "/status")).body;
  // The name is the user's: textContent only.
  document.getElementById("title").textContent = `Sweep ${status.sweep_id}: ${status.name}`;
  document.title = `${status.name} · clpsweep`;
  document.getElementById("status").textContent =
      `${clp.shortState(status.state)}: ${clp.fmt(status.points_done)} of ` +
      `${clp.fmt(status.points_total)} points done (` +
      // OK, SINGULAR, DIVERGED and FAILED apart, as the CLI counts them, and
      // UNREACHABLE when a sweep that skips them has any (the JSON gives
      // 64-bit counts as strings, "0" among them: compared as numbers).
      `${clp.fmt(clp.num(status.points_done) - clp.num(status.points_singular || 0) -
                 clp.num(status.points_diverged || 0) - clp.num(status.points_failed || 0) -
                 clp.num(status.points_unreachable || 0))} OK, ` +
      `${clp.fmt(status.points_singular || 0)} SINGULAR, ` +
      `${clp.fmt(status.points_diverged || 0)} DIVERGED, ` +
      `${clp.fmt(status.points_failed || 0)} FAILED` +
      (clp.num(status.points_unreachable) > 0
        ? `, ${clp.fmt(status.points_unreachable)} UNREACHABLE` : "") +
      `; ${clp.fmt(status.points_cached || 0)} cached)` +
      // A large sweep's points are stored after its submission, a piece at
      // a time; its jobs follow them.
      (clp.num(status.points_to_write) > 0 && status.state !== "SWEEP_STATE_CANCELLED"
        ? `, storing its points: ${clp.fmt(clp.num(status.points_total) -
                                             clp.num(status.points_to_write))} of ` +
          `${clp.fmt(status.points_total)} written`
        : "") +
      (status.rate_per_s !== null ? `, ${clp.fmt(status.rate_per_s, 3)} points/s` : "") +
      (status.eta_s !== null && status.eta_s > 0 ? `, ETA ${clp.duration(status.eta_s)}` : "");
  // The points stored so far: a large sweep's grow while its points are
  // written, and with them the axes' values the menus offer.
  const stored = clp.num(status.points_total) - (clp.num(status.points_to_write) || 0);
  const version = [stored, status.points_done, status.state].join("/");
  if (version === lastVersion) return;
  const totalChanged = !lastVersion || lastVersion.split("/")[0] !== String(stored);
  lastVersion = version;
  if (totalChanged || !detail) {
    detail = (await clp.api(base)).body;
    buildControls();
  }
  const final = !["SWEEP_STATE_RUNNING", "SWEEP_STATE_PENDING"].includes(status.state);
  await redraw(final);
  window.clpsweepDrawnMs = performance.now();
  if (final || Date.now() - lastFits > 10000) {
    lastFits = Date.now();
    await drawFits();
  }
});
