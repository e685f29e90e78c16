// A regime map (GET /api/v1/sweeps/ID/map: the map `clpsweep map` and
// `plot --kind map` draw, from the same code) as SVG: the triangulation,
// each triangle tinted by its corners' class where they agree; the points
// coloured by regime (or by the metric on a ramp); the boundary polylines in
// black over their uncertainty (a grey box of half the crossed edge's
// extents at each vertex: the true boundary crosses that edge somewhere);
// the axes with their units. Every string from the API is set as text.
"use strict";

const regimeMap = (() => {
  const ns = "http://www.w3.org/2000/svg";
  const axisLabels = {
    r: "r (m)", rho: "ρ (m)", w0: "ω0 (rad/s)", dls_lambda: "DLS λ (m)",
    gp_gain: "GP k0 (dimensionless)", link_scale: "link scale (dimensionless)",
  };
  const classColours = {
    "CHAOTIC": "#d62728", "not CHAOTIC": "#1f77b4", "PERIODIC": "#2ca02c",
    "UNSETTLED": "#ff7f0e", "below the level": "#1f77b4", "at or above the level": "#d62728",
  };
  const holeColour = "#7f7f7f";

  function node(tag, attrs, ...children) {
    const n = document.createElementNS(ns, tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v !== undefined && v !== null) n.setAttribute(k, String(v));
    }
    for (const c of children) {
      if (c === null || c === undefined) continue;
      n.appendChild(typeof c === "string" ? document.createTextNode(c) : c);
    }
    return n;
  }

  // About `count` round ticks over [lo, hi].
  function ticks(lo, hi, count) {
    const span = hi - lo;
    if (!(span > 0)) return [lo];
    const raw = span / count, p = Math.pow(10, Math.floor(Math.log10(raw)));
    const step = [1, 2, 2.5, 5, 10].map((m) => m * p).find((s) => s >= raw) || raw;
    const out = [];
    for (let t = Math.ceil(lo / step - 1e-9) * step; t <= hi + step * 1e-9; t += step) {
      out.push(Math.abs(t) < step * 1e-9 ? 0 : t);
    }
    return out;
  }

  function axisLabel(axis) { return axisLabels[axis] || axis; }

  // The class of a point's value: a class map's name, null for a hole.
  function classOf(map, value) {
    if (value === null) return null;
    const v = map.level !== null ? (value >= map.level ? 1 : 0) : value;
    const c = map.classes.find((k) => k.value === v);
    return c ? c.name : String(v);
  }

  function draw(container, map, options) {
    const {title, onPoint} = options;
    const byClass = map.metric === "regime" || map.level !== null;
    const width = 760, height = 480;
    const box = {left: 72, right: width - 190, top: 16, bottom: height - 52};
    const xs = map.x_values, ys = map.y_values;
    const x0 = xs[0], x1 = xs[xs.length - 1], y0 = ys[0], y1 = ys[ys.length - 1];
    const sx = (x) => box.left + (x - x0) / (x1 - x0) * (box.right - box.left);
    const sy = (y) => box.bottom - (y - y0) / (y1 - y0) * (box.bottom - box.top);
    const pts = map.points;

    // A numeric metric without a level: a ramp over its range.
    let lo = Infinity, hi = -Infinity;
    for (const p of pts) {
      if (p.value !== null) { lo = Math.min(lo, p.value); hi = Math.max(hi, p.value); }
    }
    const rampColour = (v) => {
      const [r, g, b] = clp.colour(hi > lo ? (v - lo) / (hi - lo) : 0.5);
      return `rgb(${r},${g},${b})`;
    };
    const colourOf = (p) => p.value === null ? null
        : byClass ? (classColours[classOf(map, p.value)] || "#9467bd") : rampColour(p.value);

    const svg = node("svg", {width, height, viewBox: `0 0 ${width} ${height}`,
                             class: "regime-map", role: "img"});
    svg.appendChild(node("rect", {x: box.left, y: box.top, width: box.right - box.left,
                                  height: box.bottom - box.top, fill: "#fff", stroke: "#999"}));

    // The triangulation: tinted by the corners' class where they agree (the
    // mean value's colour for a number), outlined in light grey.
    const mesh = node("g", {class: "triangles"});
    for (const t of map.triangles) {
      const corners = t.map((i) => pts[i]);
      let fill = "none";
      if (corners.every((c) => c.value !== null)) {
        if (byClass) {
          const names = corners.map((c) => classOf(map, c.value));
          if (names.every((n) => n === names[0])) fill = classColours[names[0]] || "none";
        } else {
          fill = rampColour((corners[0].value + corners[1].value + corners[2].value) / 3);
        }
      }
      mesh.appendChild(node("polygon", {
        points: corners.map((c) => `${sx(c.x).toFixed(2)},${sy(c.y).toFixed(2)}`).join(" "),
        fill, "fill-opacity": byClass ? 0.14 : 0.35, stroke: "#b8b8b8", "stroke-width": 0.6}));
    }
    svg.appendChild(mesh);

    // The boundary's uncertainty, then the boundary over it.
    const band = node("g", {class: "uncertainty"});
    const lines = node("g", {class: "boundary"});
    let vertices = 0, maxDx = 0, maxDy = 0;
    for (const line of map.boundary) {
      const path = [];
      for (const v of line.vertices) {
        vertices++;
        maxDx = Math.max(maxDx, v.dx);
        maxDy = Math.max(maxDy, v.dy);
        band.appendChild(node("rect", {
          x: sx(v.x - v.dx).toFixed(2), y: sy(v.y + v.dy).toFixed(2),
          width: Math.max(1, sx(v.x + v.dx) - sx(v.x - v.dx)).toFixed(2),
          height: Math.max(1, sy(v.y - v.dy) - sy(v.y + v.dy)).toFixed(2),
          fill: "#000", "fill-opacity": 0.12}));
        path.push(`${path.length ? "L" : "M"}${sx(v.x).toFixed(2)},${sy(v.y).toFixed(2)}`);
      }
      if (line.closed) path.push("Z");
      lines.appendChild(node("path", {d: path.join(" "), fill: "none", stroke: "#000",
                                      "stroke-width": 2.2, "stroke-linejoin": "round"},
                             node("title", {}, `boundary ${line.a} | ${line.b}`)));
    }
    svg.append(band, lines);

    // The points.
    const dots = node("g", {class: "points"});
    let holes = 0;
    pts.forEach((p, i) => {
      const colour = colourOf(p);
      if (colour === null) holes++;
      const what = p.value === null ? "hole (not OK)"
          : byClass ? classOf(map, p.value) : clp.fmt(p.value, 5);
      const dot = node("circle", {
        cx: sx(p.x).toFixed(2), cy: sy(p.y).toFixed(2), r: 3.2,
        fill: colour === null ? "#fff" : colour, stroke: colour === null ? holeColour : "#222",
        "stroke-width": colour === null ? 1.4 : 0.5, class: "point", "data-index": i},
        node("title", {}, `${map.x_axis} = ${clp.fmt(p.x, 6)}, ${map.y_axis} = ` +
                          `${clp.fmt(p.y, 6)}: ${what}` +
                          (p.index !== null && p.index !== undefined ? ` (point #${p.index})` : "")));
      // A point the sweep holds opens its point page.
      if (onPoint && p.index !== null && p.index !== undefined) {
        dot.style.cursor = "pointer";
        dot.dataset.point = String(p.index);
        dot.addEventListener("click", () => onPoint(p));
      }
      dots.appendChild(dot);
    });
    svg.appendChild(dots);

    // Axes: ticks, values and the labels with their units.
    const axes = node("g", {class: "axes", "font-size": 12, fill: "#333"});
    for (const t of ticks(x0, x1, 7)) {
      const x = sx(t);
      axes.append(node("line", {x1: x, x2: x, y1: box.bottom, y2: box.bottom + 5, stroke: "#555"}),
                  node("text", {x, y: box.bottom + 18, "text-anchor": "middle"}, clp.fmt(t, 4)));
    }
    for (const t of ticks(y0, y1, 6)) {
      const y = sy(t);
      axes.append(node("line", {x1: box.left - 5, x2: box.left, y1: y, y2: y, stroke: "#555"}),
                  node("text", {x: box.left - 8, y: y + 4, "text-anchor": "end"}, clp.fmt(t, 4)));
    }
    axes.append(
        node("text", {x: (box.left + box.right) / 2, y: height - 12, "text-anchor": "middle",
                      "font-size": 13, class: "x-label"}, axisLabel(map.x_axis)),
        node("text", {x: 16, y: (box.top + box.bottom) / 2, "text-anchor": "middle",
                      "font-size": 13, class: "y-label",
                      transform: `rotate(-90 16 ${(box.top + box.bottom) / 2})`},
             axisLabel(map.y_axis)));
    svg.appendChild(axes);

    // The legend.
    const legend = node("g", {class: "legend", "font-size": 12, fill: "#333"});
    let ly = box.top + 10;
    const lx = box.right + 18;
    const entry = (mark, text) => {
      legend.append(mark, node("text", {x: lx + 18, y: ly + 4}, text));
      ly += 20;
    };
    if (byClass) {
      for (const c of map.classes) {
        entry(node("circle", {cx: lx + 6, cy: ly, r: 4, fill: classColours[c.name] || "#9467bd",
                              stroke: "#222", "stroke-width": 0.5}), c.name);
      }
    } else if (Number.isFinite(lo)) {
      entry(node("circle", {cx: lx + 6, cy: ly, r: 4, fill: rampColour(hi), stroke: "#222",
                            "stroke-width": 0.5}), `${map.metric} ${clp.fmt(hi, 4)}`);
      entry(node("circle", {cx: lx + 6, cy: ly, r: 4, fill: rampColour(lo), stroke: "#222",
                            "stroke-width": 0.5}), `${map.metric} ${clp.fmt(lo, 4)}`);
    }
    if (holes) {
      entry(node("circle", {cx: lx + 6, cy: ly, r: 4, fill: "#fff", stroke: holeColour,
                            "stroke-width": 1.4}), "hole (not OK)");
    }
    entry(node("line", {x1: lx, x2: lx + 12, y1: ly, y2: ly, stroke: "#000", "stroke-width": 2.2}),
          "boundary");
    entry(node("rect", {x: lx, y: ly - 6, width: 12, height: 12, fill: "#000",
                        "fill-opacity": 0.12}), "its uncertainty");
    entry(node("polygon", {points: `${lx},${ly + 6} ${lx + 12},${ly + 6} ${lx},${ly - 6}`,
                           fill: "none", stroke: "#b8b8b8"}), "triangulation");
    svg.appendChild(legend);

    svg.dataset.points = String(pts.length);
    svg.dataset.holes = String(holes);
    svg.dataset.triangles = String(map.triangles.length);
    svg.dataset.lines = String(map.boundary.length);
    svg.dataset.vertices = String(vertices);

    const figure = clp.el("figure", {class: "regime-map"});
    figure.appendChild(clp.el("figcaption", {}, title));
    figure.appendChild(svg);
    figure.appendChild(clp.el("div", {class: "note"},
        `${pts.length} points (${holes} holes), ${map.triangles.length} triangles, ` +
        `${map.boundary.length} boundary lines, ${vertices} vertices` +
        (vertices ? `; located to ±${clp.fmt(maxDx, 3)} in ${map.x_axis}, ` +
                    `±${clp.fmt(maxDy, 3)} in ${map.y_axis} (half the largest crossed edge)`
                  : "") +
        (map.off_lattice ? `; ${map.off_lattice} points off the map's lattice left out` : "")));
    container.appendChild(figure);
    return svg;
  }

  return {draw, axisLabel};
})();
