// The workers page: each worker's last call, whether it holds leases (a
// call within the lease TTL), and its results and rate.
"use strict";

clp.header("Workers");
const rows = document.querySelector("#workers tbody");

clp.every(2000, async () => {
  const {body: data} = await clp.api("/api/v1/workers");
  const stats = (await clp.api("/api/v1/stats")).body;
  document.getElementById("summary").textContent =
      `${clp.fmt(stats.workers_active)} active in the last ${clp.fmt(stats.window_s)} s, ` +
      `${clp.fmt(stats.results_per_s, 3)} results/s, ${clp.fmt(stats.jobs_queued)} jobs queued, ` +
      `${clp.fmt(stats.jobs_leased)} leased; engine ${stats.engine_version}`;
  clp.clear(rows);
  for (const w of data.workers) {
    rows.appendChild(clp.el("tr", {},
        clp.el("td", {class: "name"}, w.worker_id),
        clp.el("td", {class: w.leasing ? "state running" : "state"}, w.leasing ? "yes" : "no"),
        clp.el("td", {class: "num"}, clp.duration(w.seconds_since_last_call) + " ago"),
        clp.el("td", {class: "num"}, clp.fmt(w.jobs_leased)),
        clp.el("td", {class: "num"}, clp.fmt(w.results)),
        clp.el("td", {class: "num"}, clp.fmt(w.results_per_s, 3) + "/s")));
  }
});
