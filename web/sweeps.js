// The sweeps page: every sweep with its counts, rate and ETA, polled with
// ETags (an unchanged list costs a 304 and no redraw).
"use strict";

clp.header("Sweeps");
const body = document.querySelector("#sweeps tbody");

clp.every(2000, async () => {
  const {body: data, changed} = await clp.api("/api/v1/sweeps?limit=200");
  if (!changed) return;
  clp.clear(body);
  document.getElementById("empty").hidden = data.sweeps.length > 0;
  for (const s of data.sweeps) {
    const total = clp.num(s.points_total), done = clp.num(s.points_done);
    const pending = total - done;
    const bar = clp.el("progress", {max: String(total), value: String(done)});
    body.appendChild(clp.el("tr", {dataset: {sweep: s.sweep_id}},
        clp.el("td", {}, clp.el("a", {href: "/sweep?id=" + encodeURIComponent(s.sweep_id)},
                                s.sweep_id)),
        // The name is the user's: text, never markup.
        clp.el("td", {class: "name"}, clp.el("a", {href: "/sweep?id=" +
                                                   encodeURIComponent(s.sweep_id)}, s.name)),
        clp.el("td", {class: "state " + clp.shortState(s.state).toLowerCase()},
               clp.shortState(s.state)),
        clp.el("td", {class: "num"}, clp.fmt(done)),
        clp.el("td", {class: "num"}, clp.fmt(s.points_failed)),
        clp.el("td", {class: "num"}, clp.fmt(s.points_cached)),
        clp.el("td", {class: "num"}, clp.fmt(pending)),
        clp.el("td", {}, bar, " ", total > 0 ? (100 * done / total).toFixed(0) + "%" : ""),
        clp.el("td", {class: "num"}, s.rate_per_s === null ? "–" : clp.fmt(s.rate_per_s, 3) + "/s"),
        clp.el("td", {class: "num"}, clp.duration(s.eta_s))));
  }
});
