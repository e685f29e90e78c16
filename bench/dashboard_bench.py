"""The dashboard's two figures in docs/BENCHMARKS.md, in a real headless Chromium.

    python3 bench/dashboard_bench.py --bin build [--repeat 5] [--window 20]

1. Time to first plot: a finished 10,000-point sweep (clpsweep_dashboard_fill:
   100 r x 100 rho, synthetic results of a 3R point's shape) served by
   clpsweep-server; a fresh tab opens /sweep?id=1 and the page records
   performance.now() when its first curve is drawn (window.clpsweepFirstPlotMs,
   from the navigation's start) and when the map and spectrum are drawn too
   (window.clpsweepDrawnMs). The first visit after the server starts reads the
   points; later ones may be answered from the reply cache: both are printed.
2. The coordinator's CPU with ten dashboards open during a sweep against none:
   a real sweep computed by a real worker (one thread); the coordinator's
   user + system CPU time (/proc/PID/stat) over windows of --window seconds,
   alternately with no page and with ten tabs on the sweep's page, together
   with the results that landed in each window.
"""

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "web"))
import cdp  # noqa: E402

CLIENT = "client-token-0123456789abcdef"
WORKER = "worker-token-0123456789abcdef"


def env():
    e = dict(os.environ)
    e["CLPSWEEP_CLIENT_TOKEN"] = CLIENT
    e["CLPSWEEP_WORKER_TOKEN"] = WORKER
    return e


def start_server(bin_dir, db, log):
    server = subprocess.Popen(
        [os.path.join(bin_dir, "server", "clpsweep-server"), "--listen", "127.0.0.1:0", "--db", db,
         "--metrics-listen", "127.0.0.1:0", "--quiet"],
        env=env(), stdout=subprocess.PIPE, stderr=open(log, "w"), text=True)
    http = int(server.stdout.readline().split()[1])
    grpc = int(server.stdout.readline().split()[1])
    return server, http, grpc


def api(http, path):
    request = urllib.request.Request(f"http://127.0.0.1:{http}{path}",
                                     headers={"Authorization": f"Bearer {CLIENT}"})
    with urllib.request.urlopen(request, timeout=30) as response:
        return json.loads(response.read())


def cpu_seconds(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def sign_in(browser, http):
    page = browser.new_page()
    page.navigate(f"http://127.0.0.1:{http}/login")
    page.evaluate(f"document.getElementById('token').value = {json.dumps(CLIENT)}")
    page.evaluate("document.querySelector('#login button').click()")
    page.wait_for("location.pathname === '/'")
    return page


def close(browser, page):
    browser.call("Target.closeTarget", {"targetId": browser.call(
        "Target.getTargetInfo", session=page.session)["targetInfo"]["targetId"]})


def first_plot(args, work):
    db = os.path.join(work, "big.db")
    fill = subprocess.run([os.path.join(args.bin, "bench", "clpsweep_dashboard_fill"), "--db", db,
                           "--r", "100", "--rho", "100"], capture_output=True, text=True)
    assert fill.returncode == 0, fill.stderr
    print(fill.stdout.strip())
    server, http, _ = start_server(args.bin, db, os.path.join(work, "big.log"))
    try:
        with cdp.Browser() as browser:
            close(browser, sign_in(browser, http))
            plot, drawn = [], []
            for _ in range(args.repeat):
                page = browser.new_page()
                page.navigate(f"http://127.0.0.1:{http}/sweep?id=1")
                page.wait_for("window.clpsweepDrawnMs !== undefined", timeout=120)
                plot.append(page.evaluate("window.clpsweepFirstPlotMs"))
                drawn.append(page.evaluate("window.clpsweepDrawnMs"))
                points = page.evaluate("document.getElementById('curve').dataset.points")
                close(browser, page)
            print(f"10,000-point sweep, first plot (curve of {points} points): "
                  f"first visit {plot[0]:.0f} ms, later visits median "
                  f"{statistics.median(plot[1:]):.0f} ms ({min(plot[1:]):.0f}-{max(plot[1:]):.0f})")
            print(f"  everything drawn (curve, map 100x100, spectrum, fits): first visit "
                  f"{drawn[0]:.0f} ms, later median {statistics.median(drawn[1:]):.0f} ms")
    finally:
        server.terminate()
        server.wait()


def cpu_with_dashboards(args, work):
    db = os.path.join(work, "run.db")
    server, http, grpc = start_server(args.bin, db, os.path.join(work, "run.log"))
    worker = None
    try:
        spec = {"name": "cpu bench", "robots": [{"joints": 3}, {"joints": 4}], "resolver": "CLP",
                "r": {"start": 0.5, "stop": 2.5, "step": 0.0005}, "rho": {"values": [0.1]},
                "w0": {"values": [3.0]}, "dt": 0.001, "cycles": 20, "transient_cycles": 2,
                "analyses": ["DIMENSIONS", "SPECTRUM"], "points_per_job": 1}
        path = os.path.join(work, "spec.json")
        with open(path, "w") as f:
            json.dump(spec, f)
        subprocess.run([os.path.join(args.bin, "client", "clpsweep"), "submit", path, "--server",
                        f"127.0.0.1:{grpc}"], env=env(), check=True, capture_output=True)
        worker = subprocess.Popen(
            [os.path.join(args.bin, "worker", "clpsweep-worker"), "--coordinator",
             f"127.0.0.1:{grpc}", "--threads", "1", "--quiet"],
            env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(5)
        rows = []
        with cdp.Browser() as browser:
            close(browser, sign_in(browser, http))
            for window in ["none", "ten", "none", "ten"]:
                pages = []
                if window == "ten":
                    for _ in range(10):
                        page = browser.new_page()
                        page.navigate(f"http://127.0.0.1:{http}/sweep?id=1")
                        pages.append(page)
                    for page in pages:
                        page.wait_for("window.clpsweepDrawnMs !== undefined", timeout=120)
                done0 = int(api(http, "/api/v1/sweeps/1/status")["points_done"])
                cpu0, t0 = cpu_seconds(server.pid), time.monotonic()
                time.sleep(args.window)
                cpu1, t1 = cpu_seconds(server.pid), time.monotonic()
                done1 = int(api(http, "/api/v1/sweeps/1/status")["points_done"])
                for page in pages:
                    close(browser, page)
                rows.append((window, 100 * (cpu1 - cpu0) / (t1 - t0), (done1 - done0) / (t1 - t0)))
                print(f"  {window:>4} dashboards: coordinator CPU {rows[-1][1]:.1f}% of a core, "
                      f"{rows[-1][2]:.1f} results/s")
                if done1 >= int(api(http, "/api/v1/sweeps/1/status")["points_total"]):
                    print("  the sweep ended inside the window: make it longer")
        none = [r[1] for r in rows if r[0] == "none"]
        ten = [r[1] for r in rows if r[0] == "ten"]
        print(f"coordinator CPU during a sweep: none open {statistics.mean(none):.1f}%, "
              f"ten open {statistics.mean(ten):.1f}% of a core (windows of {args.window} s)")
    finally:
        if worker:
            worker.send_signal(signal.SIGKILL)
            worker.wait()
        server.terminate()
        server.wait()


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--bin", required=True)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--window", type=float, default=20)
    parser.add_argument("--part", choices=["all", "plot", "cpu"], default="all")
    args = parser.parse_args()
    work = tempfile.mkdtemp(prefix="clpsweep-dashboard-bench-")
    if args.part in ("all", "plot"):
        first_plot(args, work)
    if args.part in ("all", "cpu"):
        cpu_with_dashboards(args, work)


if __name__ == "__main__":
    main()
