// A surface's series drawn as a heat map on a canvas: one cell per (x, y)
// of the series, in index order; holes (done false) drawn as the grey
// hatched completeness mask, never as a colour. Clicking a cell opens its
// point.
"use strict";

function drawHeatmap(container, series, options) {
  const {xLabel, yLabel, log, onCell, title} = options;
  const nx = series.x.length, ny = Math.max(1, series.y.length);
  const values = series.values;
  let lo = Infinity, hi = -Infinity;
  for (const v of values) {
    if (v === null) continue;
    const t = log ? (v > 0 ? Math.log10(v) : null) : v;
    if (t === null) continue;
    lo = Math.min(lo, t);
    hi = Math.max(hi, t);
  }
  const figure = clp.el("figure", {class: "heatmap"});
  figure.appendChild(clp.el("figcaption", {}, title));
  const width = 520, height = 300;
  const canvas = clp.el("canvas", {width: String(width), height: String(height)});
  figure.appendChild(canvas);
  const readout = clp.el("div", {class: "note"}, " ");
  const scale = clp.el("div", {class: "note"},
      Number.isFinite(lo) ? `${log ? "log10 " : ""}range ${clp.fmt(lo)} … ${clp.fmt(hi)}; ` +
                            `x: ${xLabel} ${clp.fmt(series.x[0])} … ${clp.fmt(series.x[nx - 1])}` +
                            (series.y.length ? `, y: ${yLabel} ${clp.fmt(series.y[0])} … ` +
                                               `${clp.fmt(series.y[ny - 1])}` : "")
                          : "no value yet");
  figure.append(scale, readout);
  container.appendChild(figure);

  // Cells at one pixel each, scaled up without smoothing.
  const image = document.createElement("canvas");
  image.width = nx;
  image.height = ny;
  const ictx = image.getContext("2d");
  const pixels = ictx.createImageData(nx, ny);
  let holes = 0, done = 0;
  for (let iy = 0; iy < ny; iy++) {
    for (let ix = 0; ix < nx; ix++) {
      const cell = iy * nx + ix;
      const row = ny - 1 - iy;  // y grows upwards
      const p = 4 * (row * nx + ix);
      const v = values[cell];
      const t = v === null ? null : log ? (v > 0 ? Math.log10(v) : null) : v;
      if (t === null) {
        holes++;
        pixels.data.set([0, 0, 0, 0], p);
        continue;
      }
      done++;
      pixels.data.set([...clp.colour(hi > lo ? (t - lo) / (hi - lo) : 0.5), 255], p);
    }
  }
  ictx.putImageData(pixels, 0, 0);
  const ctx = canvas.getContext("2d");
  // The mask: hatched grey under everything, showing where no value is.
  ctx.fillStyle = "#d9d9d9";
  ctx.fillRect(0, 0, width, height);
  ctx.strokeStyle = "#9a9a9a";
  ctx.lineWidth = 1;
  for (let d = -height; d < width; d += 8) {
    ctx.beginPath();
    ctx.moveTo(d, height);
    ctx.lineTo(d + height, 0);
    ctx.stroke();
  }
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(image, 0, 0, width, height);
  canvas.dataset.cells = String(nx * ny);
  canvas.dataset.holes = String(holes);
  canvas.dataset.done = String(done);

  const cellAt = (event) => {
    const rect = canvas.getBoundingClientRect();
    const ix = Math.floor((event.clientX - rect.left) / rect.width * nx);
    const row = Math.floor((event.clientY - rect.top) / rect.height * ny);
    const iy = ny - 1 - row;
    if (ix < 0 || ix >= nx || iy < 0 || iy >= ny) return null;
    return {ix, iy, cell: iy * nx + ix};
  };
  canvas.addEventListener("mousemove", (event) => {
    const at = cellAt(event);
    if (!at) return;
    const v = values[at.cell];
    readout.textContent = `${xLabel} = ${clp.fmt(series.x[at.ix])}` +
        (series.y.length ? `, ${yLabel} = ${clp.fmt(series.y[at.iy])}` : "") +
        `: ${v === null ? "hole" : clp.fmt(v)}`;
  });
  canvas.addEventListener("click", (event) => {
    const at = cellAt(event);
    if (at && onCell) onCell(at.cell);
  });
  return canvas;
}
