"""The dashboard in a real headless Chromium (tests/web/cdp.py), against a
real coordinator and worker on loopback.

    python3 tests/web/dashboard_test.py --bin BUILD_DIR --out OUT_DIR

It loads a running sweep's page, waits for the plot, and checks in the page
(the plot's data and the DOM) that the curve has as many points as the
store (the SQLite file, read directly) has results, that it grows as more
land, that a point not computed is a gap (null, never 0), that a hostile
sweep name is shown as text, and that a wrong token gets the login page;
and that `clpsweep run --ui` prints an address that opens the dashboard
signed in, once, and serves until SIGINT after the sweep; and that a sweep refined by
`clpsweep map` has its regime map drawn (points, triangles, boundary paths and their
uncertainty, as the map route says; axes with units). Screenshots of
every page go to OUT_DIR. Exits 77 (skipped) without a Chromium.
"""

import argparse
import json
import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
import unittest
import urllib.request

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cdp  # noqa: E402

CLIENT_TOKEN = "client-token-0123456789abcdef"
WORKER_TOKEN = "worker-token-0123456789abcdef"
HOSTILE = '<script>window.pwned=1</script><img src=x onerror="window.pwned=2">'
ARGS = None


def sweep_spec(name, r_step=0.1, cycles=20):
    return {
        "name": name, "robots": [{"joints": 3}, {"joints": 4}], "resolver": "CLP",
        "r": {"start": 0.5, "stop": 2.5, "step": r_step}, "rho": {"values": [0.1]},
        "w0": {"values": [3.0]}, "dt": 0.001, "cycles": cycles, "transient_cycles": 2,
        "analyses": ["DIMENSIONS", "SPECTRUM", "PHASE_PLANE"], "points_per_job": 1,
    }


def env():
    e = dict(os.environ)
    e["CLPSWEEP_CLIENT_TOKEN"] = CLIENT_TOKEN
    e["CLPSWEEP_WORKER_TOKEN"] = WORKER_TOKEN
    return e


def read_line(process, prefix, timeout=30):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line:
            raise AssertionError(f"the process ended before printing '{prefix}'")
        if line.startswith(prefix):
            return line.strip()
    raise AssertionError(f"no '{prefix}' line in {timeout} s")


def start_server(directory, *extra):
    """A coordinator on loopback with its database in `directory` and the dashboard on;
    the process and its HTTP and gRPC ports."""
    server = subprocess.Popen(
        [os.path.join(ARGS.bin, "server", "clpsweep-server"), "--listen", "127.0.0.1:0",
         "--db", os.path.join(directory, "sweeps.db"), "--metrics-listen", "127.0.0.1:0",
         "--quiet", *extra],
        env=env(), stdout=subprocess.PIPE, text=True, stderr=subprocess.DEVNULL)
    http = int(read_line(server, "metrics ").split()[1])
    grpc = int(read_line(server, "listening ").split()[1])
    return server, http, grpc


def stop_server(server):
    server.terminate()
    server.wait(timeout=30)
    server.stdout.close()


def stored_dim_c(db, sweep_id):
    """Points of the sweep whose stored result is OK with dim_C of joint 1."""
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=10) as c:
        return c.execute(
            "SELECT count(*) FROM sweep_points p JOIN results r ON r.point_id = p.point_id "
            "JOIN result_joints j ON j.point_id = p.point_id AND j.joint = 0 "
            "WHERE p.sweep_id = ? AND r.status = 'OK' AND j.dim_c IS NOT NULL",
            (sweep_id,)).fetchone()[0]


def api(port, path, token=CLIENT_TOKEN):
    request = urllib.request.Request(f"http://127.0.0.1:{port}{path}",
                                     headers={"Authorization": f"Bearer {token}"})
    with urllib.request.urlopen(request, timeout=10) as response:
        return json.loads(response.read())


class DashboardTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.mkdtemp(prefix="clpsweep-dashboard-")
        cls.db = os.path.join(cls.dir, "sweeps.db")
        cls.server, cls.http, cls.grpc = start_server(cls.dir)
        spec = os.path.join(cls.dir, "spec.json")
        with open(spec, "w") as f:
            json.dump(sweep_spec(HOSTILE), f)
        submitted = subprocess.run(
            [os.path.join(ARGS.bin, "client", "clpsweep"), "submit", spec, "--server",
             f"127.0.0.1:{cls.grpc}"], env=env(), capture_output=True, text=True, timeout=30)
        assert submitted.returncode == 0, submitted.stderr
        cls.sweep = api(cls.http, "/api/v1/sweeps")["sweeps"][0]
        cls.sweep_id = int(cls.sweep["sweep_id"])
        cls.total = int(cls.sweep["points_total"])
        cls.worker = None
        cls.browser = cdp.Browser().__enter__()
        cls.base = f"http://127.0.0.1:{cls.http}"

    @classmethod
    def tearDownClass(cls):
        cls.browser.__exit__(None, None, None)
        if cls.worker:
            cls.worker.send_signal(signal.SIGCONT)
            cls.worker.kill()
            cls.worker.wait()
        stop_server(cls.server)

    def shot(self, page, name):
        page.screenshot(os.path.join(ARGS.out, name), full_page=True)

    def sign_in(self, page, token):
        page.navigate(self.base + "/login")
        page.wait_for("document.getElementById('token')")
        page.evaluate(f"document.getElementById('token').value = {json.dumps(token)}")
        page.evaluate("document.querySelector('#login button').click()")

    # -------------------------------------------------------------- tests

    def test_1_a_wrong_token_gets_the_login_page(self):
        page = self.browser.new_page()
        for path in ("/", f"/sweep?id={self.sweep_id}", "/workers"):
            page.navigate(self.base + path)
            page.wait_for("document.getElementById('login-page')")
            self.assertIsNone(page.evaluate("document.getElementById('sweeps')"))
        self.sign_in(page, "not-the-token-0123456789abcdef")
        page.wait_for("document.getElementById('message').textContent.length > 0")
        self.assertEqual(page.evaluate("document.getElementById('message').textContent"),
                         "invalid token")
        self.assertTrue(page.evaluate("location.pathname === '/login'"))
        self.shot(page, "login_wrong_token.png")
        # The API agrees: no data without the token.
        with self.assertRaises(urllib.error.HTTPError) as e:
            api(self.http, "/api/v1/sweeps", token="not-the-token-0123456789abcdef")
        self.assertEqual(e.exception.code, 401)

    def test_2_sweeps_page_shows_a_hostile_name_as_text(self):
        page = self.browser.new_page()
        self.sign_in(page, CLIENT_TOKEN)
        page.wait_for("document.querySelectorAll('#sweeps tbody tr').length === 1")
        self.assertEqual(page.evaluate("document.querySelector('#sweeps td.name').textContent"),
                         HOSTILE)
        self.assertEqual(page.evaluate("document.querySelectorAll('#sweeps img').length"), 0)
        self.assertEqual(page.evaluate("document.querySelectorAll('main script').length"), 0)
        self.assertIsNone(page.evaluate("window.pwned === undefined ? null : window.pwned"))
        self.assertEqual(page.console_errors(), [])
        self.shot(page, "sweeps.png")

    def test_3_the_curve_counts_what_the_store_holds_and_grows(self):
        page = self.browser.new_page()
        self.sign_in(page, CLIENT_TOKEN)
        page.wait_for("location.pathname === '/'")
        page.navigate(f"{self.base}/sweep?id={self.sweep_id}")
        # Nothing computed yet: the plot draws, every cell a hole.
        page.wait_for("document.querySelector('#curve canvas') && "
                      "document.getElementById('curve').dataset.points === '0'", timeout=30)
        self.assertEqual(page.evaluate("document.getElementById('title').textContent"),
                         f"Sweep {self.sweep_id}: {HOSTILE}")
        self.assertEqual(page.evaluate("document.querySelectorAll('h1 img, h1 script').length"), 0)
        self.assertIsNone(page.evaluate("window.pwned === undefined ? null : window.pwned"))
        self.assertEqual(int(page.evaluate("document.getElementById('curve').dataset.holes")),
                         self.total)

        type(self).worker = subprocess.Popen(
            [os.path.join(ARGS.bin, "worker", "clpsweep-worker"), "--coordinator",
             f"127.0.0.1:{self.grpc}", "--threads", "1", "--jobs-per-thread", "1",
             "--worker-id", "browser-test", "--quiet"],
            env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        shown = []
        for _ in range(2):
            # Let some results land, hold the worker, and compare the page
            # with the store once the page has caught up.
            deadline = time.monotonic() + 60
            while stored_dim_c(self.db, self.sweep_id) < (shown[-1] if shown else 0) + 5:
                self.assertLess(time.monotonic(), deadline, "results do not land")
                time.sleep(0.2)
            self.worker.send_signal(signal.SIGSTOP)
            time.sleep(1.0)  # an upload under way lands or not
            stored = stored_dim_c(self.db, self.sweep_id)
            self.assertLess(stored, self.total, "the sweep ended too soon to see it grow")
            page.wait_for(f"document.getElementById('curve').dataset.points === '{stored}'",
                          timeout=20)
            # In the plot's own data: one value per stored result, null for
            # the others (a gap), never 0.
            data = page.evaluate("curvePlot.data.slice(1).map((s) => s.map((v) => v))")
            values = [v for s in data for v in s if v is not None]
            nulls = sum(1 for s in data for v in s if v is None)
            self.assertEqual(len(values), stored)
            self.assertNotIn(0, values)
            self.assertEqual(len(data), 2)  # one curve per robot
            self.assertEqual(nulls, self.total - stored)
            self.assertEqual(page.evaluate("curvePlot.series[1].spanGaps"), False)
            # A hole between two values (a pending point) is a break in the
            # curve: uPlot draws a gap there.
            self.shot(page, f"sweep_running_{len(shown)}.png")
            shown.append(stored)
            self.worker.send_signal(signal.SIGCONT)
        self.assertGreater(shown[1], shown[0], "the curve did not grow")

        # To the end: every point in, holes only where no dim_C exists.
        deadline = time.monotonic() + 240
        while api(self.http, f"/api/v1/sweeps/{self.sweep_id}/status")["state"] != \
                "SWEEP_STATE_DONE":
            self.assertLess(time.monotonic(), deadline, "the sweep did not finish")
            time.sleep(0.5)
        stored = stored_dim_c(self.db, self.sweep_id)
        page.wait_for(f"document.getElementById('curve').dataset.points === '{stored}'",
                      timeout=20)
        # The fit tables, as many rows as the API's (this sweep has one rho,
        # so no DC law, and no response, so no fractional fit: none).
        fits = len(api(self.http, f"/api/v1/sweeps/{self.sweep_id}/fits")["rows"])
        page.wait_for(f"document.getElementById('fits-note').textContent === '{fits} rows'",
                      timeout=20)
        self.assertEqual(page.evaluate("document.querySelectorAll('#fits tbody tr').length"), fits)
        page.wait_for("document.querySelectorAll('#map canvas').length > 0 && "
                      "document.querySelectorAll('#spectrum canvas').length > 0", timeout=20)
        mask = page.evaluate("document.querySelector('#map canvas').dataset.cells")
        self.assertEqual(int(mask), 21)  # one robot a map, 21 r x 1 rho
        self.assertEqual(page.console_errors(), [])
        self.shot(page, "sweep_done.png")

        # dim_L has error bars (the range over blocks) in the plot's data.
        page.evaluate("(() => { const m = document.getElementById('metric'); m.value = 'dim_l';"
                      " m.dispatchEvent(new Event('change')); })()")
        page.wait_for("window.clpsweepCurve.metric === 'dim_l' && "
                      "window.clpsweepCurve.series[0].lo !== null && "
                      "document.querySelector('#map figcaption') && "
                      "document.querySelector('#map figcaption').textContent.startsWith('dim_l')")
        self.shot(page, "sweep_dim_l.png")

        # The map links to the point: a click on its first cell opens it.
        page.evaluate("(() => { const c = document.querySelector('#map canvas');"
                      " const r = c.getBoundingClientRect();"
                      " c.dispatchEvent(new MouseEvent('click', {clientX: r.left + 3,"
                      " clientY: r.top + r.height / 2, bubbles: true})); })()")
        page.wait_for("location.pathname === '/point'")
        page.wait_for("document.querySelectorAll('#phase canvas').length === 3 && "
                      "document.querySelector('#spectrum canvas')", timeout=20)
        self.assertEqual(page.evaluate("new URLSearchParams(location.search).get('index')"), "0")
        self.assertIn(HOSTILE, page.evaluate("document.getElementById('title').textContent"))
        self.assertEqual(page.console_errors(), [])
        self.shot(page, "point.png")

        page.navigate(self.base + "/workers")
        page.wait_for("document.querySelectorAll('#workers tbody tr').length === 1")
        self.assertEqual(page.evaluate("document.querySelector('#workers td.name').textContent"),
                         "browser-test")
        self.shot(page, "workers.png")

    def test_4_run_ui_opens_signed_in_once_and_serves_until_sigint(self):
        spec = os.path.join(self.dir, "run.json")
        with open(spec, "w") as f:
            json.dump(sweep_spec("run --ui", r_step=0.5, cycles=10), f)
        run = subprocess.Popen(
            [os.path.join(ARGS.bin, "client", "clpsweep"), "run", spec, "--ui", "--threads", "1",
             "--out", os.path.join(self.dir, "run")],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            url = read_line(run, "dashboard ").split()[1]
            self.assertRegex(url, r"^http://127\.0\.0\.1:\d+/login\?once=[0-9a-f]{64}$")
            page = self.browser.new_page()
            page.navigate(url)
            page.wait_for("location.pathname === '/' && "
                          "document.querySelectorAll('#sweeps tbody tr').length === 1")
            self.assertEqual(page.evaluate("document.querySelector('#sweeps td.name').textContent"),
                             "run --ui")
            read_line(run, "the sweep has ended", timeout=120)
            page.navigate(page.evaluate("location.origin") + "/sweep?id=1")
            page.wait_for("document.getElementById('curve').dataset.points === '10'", timeout=20)
            self.shot(page, "run_ui.png")
            # The address signs in once: a second browser gets the login page.
            other = cdp.Browser().__enter__()
            try:
                second = other.new_page()
                second.navigate(url)
                second.wait_for("document.getElementById('login-page')")
            finally:
                other.__exit__(None, None, None)
            self.assertIsNone(run.poll(), "run --ui must serve until interrupted")
            run.send_signal(signal.SIGINT)
            self.assertEqual(run.wait(timeout=20), 0)
        finally:
            if run.poll() is None:
                run.kill()
                run.wait()
            run.stdout.close()
            run.stderr.close()


class RegimeMapTest(unittest.TestCase):
    """A sweep over (r, rho) refined by `clpsweep map`: the page draws its map, the points
    coloured by regime over the triangulation, the boundary and its uncertainty, as the map
    route (the code of `clpsweep map` and `plot --kind map`) says."""

    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.mkdtemp(prefix="clpsweep-regime-map-")
        cls.server, cls.http, cls.grpc = start_server(cls.dir)
        cls.worker = subprocess.Popen(
            [os.path.join(ARGS.bin, "worker", "clpsweep-worker"), "--coordinator",
             f"127.0.0.1:{cls.grpc}", "--threads", "2", "--quiet"],
            env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        cls.browser = cdp.Browser().__enter__()
        cls.base = f"http://127.0.0.1:{cls.http}"

    @classmethod
    def tearDownClass(cls):
        cls.browser.__exit__(None, None, None)
        cls.worker.kill()
        cls.worker.wait()
        stop_server(cls.server)

    def clpsweep(self, *args, timeout=300):
        run = subprocess.run(
            [os.path.join(ARGS.bin, "client", "clpsweep"), *args, "--server",
             f"127.0.0.1:{self.grpc}"], env=env(), capture_output=True, text=True,
            timeout=timeout)
        self.assertEqual(run.returncode, 0, run.stderr)
        return run.stdout

    def signed_in_page(self):
        page = self.browser.new_page()
        page.navigate(self.base + "/login")
        page.wait_for("document.getElementById('token')")
        page.evaluate(f"document.getElementById('token').value = {json.dumps(CLIENT_TOKEN)}")
        page.evaluate("document.querySelector('#login button').click()")
        page.wait_for("location.pathname === '/'")
        return page

    def test_the_page_draws_the_map_with_its_boundary(self):
        spec = os.path.join(self.dir, "plane.json")
        with open(spec, "w") as f:
            json.dump({"name": "plane", "robots": [3], "resolver": "CLP",
                       "r": [0.5, 1.0, 1.5, 2.0, 2.5], "rho": [0.05, 0.25, 0.45],
                       "w0": [3.0], "cycles": 5, "transient": "settle",
                       "max_transient_cycles": 150, "stall_cycles": 60,
                       "analyses": ["DIMENSIONS"]}, f)
        self.clpsweep("submit", spec, "--wait")
        sweep_id = api(self.http, "/api/v1/sweeps")["sweeps"][0]["sweep_id"]
        out = self.clpsweep("map", str(sweep_id), "--metric", "regime", "--resolution", "0.1",
                            "--budget", "90", "--batch", "8", "--no-plot", "--out",
                            os.path.join(self.dir, "map"))
        self.assertIn("3R: ", out)
        want = api(self.http, f"/api/v1/sweeps/{sweep_id}/map?x=r&y=rho&metric=regime")
        self.assertEqual(len(want["maps"]), 1)
        want = want["maps"][0]
        # The map added points (the grid has 15) and found a boundary.
        self.assertGreater(len(want["points"]), 15)
        self.assertGreater(len(want["boundary"]), 0)

        page = self.signed_in_page()
        page.navigate(f"{self.base}/sweep?id={sweep_id}")
        # The menus offer the map's axes; the default map is over r and rho.
        page.wait_for("document.querySelector('#rmap svg')", timeout=30)
        self.assertEqual(page.evaluate("document.getElementById('rmap-x').value"), "r")
        self.assertEqual(page.evaluate("document.getElementById('rmap-y').value"), "rho")
        # Colour by regime (three classes), as the route was asked above.
        page.evaluate("(() => { const c = document.getElementById('rmap-colour');"
                      " c.value = 'regime'; c.dispatchEvent(new Event('change')); })()")
        page.wait_for("document.querySelector('#rmap figcaption') && document.querySelector("
                      "'#rmap figcaption').textContent.includes(': regime over')", timeout=30)
        svg = "document.querySelector('#rmap svg')"
        vertices = sum(len(line["vertices"]) for line in want["boundary"])
        shown = page.evaluate(
            f"(() => {{ const s = {svg}; return {{"
            " points: s.querySelectorAll('g.points circle').length,"
            " triangles: s.querySelectorAll('g.triangles polygon').length,"
            " paths: [...s.querySelectorAll('g.boundary path')].map((p) => p.getAttribute('d')),"
            " boxes: s.querySelectorAll('g.uncertainty rect').length,"
            " x: s.querySelector('.x-label').textContent,"
            " y: s.querySelector('.y-label').textContent,"
            " legend: [...s.querySelectorAll('g.legend text')].map((t) => t.textContent),"
            " data: {...s.dataset} }; })()")
        self.assertEqual(shown["points"], len(want["points"]))
        self.assertEqual(shown["triangles"], len(want["triangles"]))
        self.assertEqual(len(shown["paths"]), len(want["boundary"]))
        for d, line in zip(shown["paths"], want["boundary"]):
            # One M and an L for each further vertex.
            self.assertEqual(d.count("M"), 1)
            self.assertEqual(d.count("L"), len(line["vertices"]) - 1)
        self.assertEqual(shown["boxes"], vertices)
        self.assertEqual(shown["x"], "r (m)")
        self.assertEqual(shown["y"], "ρ (m)")
        for c in want["classes"]:
            self.assertIn(c["name"], shown["legend"])
        self.assertIn("boundary", shown["legend"])
        self.assertEqual(shown["data"]["lines"], str(len(want["boundary"])))
        # A point's colour is its regime's: the circles of each class share one fill.
        fills = page.evaluate(
            f"[...{svg}.querySelectorAll('g.points circle')].map((c) => c.getAttribute('fill'))")
        by_value = {}
        for p, fill in zip(want["points"], fills):
            by_value.setdefault(p["value"], set()).add(fill)
        for value, colours in by_value.items():
            self.assertEqual(len(colours), 1, f"regime {value}: {colours}")
        self.assertEqual(len({next(iter(c)) for c in by_value.values()}), len(by_value))
        self.assertEqual(page.console_errors(), [])
        page.element_screenshot(os.path.join(ARGS.out, "regime_map.png"), "#rmap figure")
        page.screenshot(os.path.join(ARGS.out, "sweep_regime_map.png"), full_page=True)

        # An axis of one value: no map, and the page says why.
        page.evaluate("(() => { const c = document.getElementById('rmap-y');"
                      " c.value = 'w0'; c.dispatchEvent(new Event('change')); })()")
        page.wait_for("document.getElementById('rmap-reason')", timeout=30)
        self.assertIn("axis w0 has 1 value",
                      page.evaluate("document.getElementById('rmap-reason').textContent"))
        self.assertIsNone(page.evaluate("document.querySelector('#rmap svg')"))

        # Every point of the map is one of the sweep's, and a click on one
        # opens its point page: the last point the map added (the grid's
        # 15 are the sweep's first).
        indexes = [p["index"] for p in want["points"]]
        self.assertNotIn(None, indexes)
        self.assertEqual(len(set(indexes)), len(indexes))
        added = max(want["points"], key=lambda p: p["index"])
        self.assertGreaterEqual(added["index"], 15)
        page.navigate(f"{self.base}/sweep?id={sweep_id}")
        page.wait_for("document.querySelector('#rmap svg')", timeout=30)
        page.evaluate("(() => { const c = document.querySelector("
                      f"'#rmap svg g.points circle[data-point=\"{added['index']}\"]');"
                      " c.dispatchEvent(new MouseEvent('click', {bubbles: true})); })()")
        page.wait_for("location.pathname === '/point'", timeout=30)
        self.assertEqual(page.evaluate("new URLSearchParams(location.search).get('index')"),
                         str(added["index"]))
        point = api(self.http, f"/api/v1/sweeps/{sweep_id}/points/{added['index']}?arrays=0")
        self.assertEqual(point["coordinates"]["r"], added["x"])
        self.assertEqual(point["coordinates"]["rho"], added["y"])

    def test_the_menus_offer_the_optional_axes_the_sweep_has(self):
        spec = os.path.join(self.dir, "dls.json")
        with open(spec, "w") as f:
            json.dump({"name": "dls", "robots": [3], "resolver": "DLS", "r": [0.5, 1.5, 2.5],
                       "rho": 0.1, "dls_lambda": [0.01, 0.3], "cycles": 5,
                       "transient": "settle", "max_transient_cycles": 150,
                       "stall_cycles": 60, "analyses": ["DIMENSIONS"]}, f)
        self.clpsweep("submit", spec, "--wait")
        sweep_id = api(self.http, "/api/v1/sweeps")["sweeps"][0]["sweep_id"]
        page = self.signed_in_page()
        page.navigate(f"{self.base}/sweep?id={sweep_id}")
        page.wait_for("document.querySelector('#rmap svg')", timeout=30)
        options = lambda id: page.evaluate(  # noqa: E731
            f"[...document.getElementById('{id}').options].map((o) => o.value)")
        for menu in ("x-axis", "map-x", "map-y", "rmap-x", "rmap-y"):
            self.assertIn("dls_lambda", options(menu), menu)
            self.assertNotIn("gp_gain", options(menu), menu)
            self.assertNotIn("link_scale", options(menu), menu)
        self.assertIsNotNone(page.evaluate("document.getElementById('filter-dls_lambda')"))
        # The regime map's default axes are the two with several values.
        self.assertEqual(page.evaluate("document.getElementById('rmap-y').value"), "dls_lambda")
        self.assertEqual(page.evaluate("document.querySelector('#rmap svg .y-label').textContent"),
                         "DLS λ (m)")
        self.assertEqual(page.evaluate("document.querySelector('#rmap svg').dataset.points"),
                         "6")
        self.assertEqual(page.console_errors(), [])


class StoringTest(unittest.TestCase):
    """A sweep larger than the coordinator writes at once: its page says, while the
    coordinator stores its points after the submission, how many are written, and stops
    saying so once all are."""

    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.mkdtemp(prefix="clpsweep-storing-")
        cls.server, cls.http, cls.grpc = start_server(cls.dir, "--max-points", "200000")
        cls.browser = cdp.Browser().__enter__()
        cls.base = f"http://127.0.0.1:{cls.http}"

    @classmethod
    def tearDownClass(cls):
        cls.browser.__exit__(None, None, None)
        stop_server(cls.server)

    def test_the_page_says_how_far_the_points_are_stored(self):
        page = RegimeMapTest.signed_in_page(self)
        spec = os.path.join(self.dir, "large.json")
        with open(spec, "w") as f:
            json.dump({"name": "large", "robots": [{"joints": 3}, {"joints": 4}],
                       "resolver": "CLP", "r": {"start": 0.5, "stop": 2.5, "count": 200},
                       "rho": {"start": 0.01, "stop": 0.45, "count": 50},
                       "w0": {"start": 1, "stop": 10, "count": 10}, "cycles": 20,
                       "transient_cycles": 2}, f)
        submitted = subprocess.run(
            [os.path.join(ARGS.bin, "client", "clpsweep"), "submit", spec, "--server",
             f"127.0.0.1:{self.grpc}"], env=env(), capture_output=True, text=True, timeout=30)
        self.assertEqual(submitted.returncode, 0, submitted.stderr)
        self.assertIn("being stored", submitted.stdout)
        page.navigate(f"{self.base}/sweep?id=1")
        page.wait_for("document.getElementById('status').textContent.includes('storing')")
        status = page.evaluate("document.getElementById('status').textContent")
        self.assertRegex(status, r"storing its points: [0-9,]+ of 200,?000 written")
        self.assertNotIn("UNREACHABLE", status)  # none: a count of "0" is not shown
        page.screenshot(os.path.join(ARGS.out, "sweep_storing.png"), full_page=True)
        # The curves along r (one a robot) have the r values of the points stored when
        # the page first read the sweep; once all are stored, every one of the 200 each
        # (every one a hole: no result yet).
        first = int(page.evaluate("document.getElementById('curve').dataset.holes || '0'"))
        self.assertLess(first, 400)
        page.wait_for("!document.getElementById('status').textContent.includes('storing')",
                      timeout=120)
        self.assertEqual(int(api(self.http, "/api/v1/sweeps/1/status")["points_to_write"]), 0)
        page.wait_for("document.getElementById('curve').dataset.holes === '400'", timeout=30)
        self.assertEqual(page.console_errors(), [])


def main():
    global ARGS
    parser = argparse.ArgumentParser()
    parser.add_argument("--bin", required=True, help="the build directory")
    parser.add_argument("--out", required=True, help="where the screenshots go")
    ARGS, rest = parser.parse_known_args()
    if not cdp.find_chromium():
        print("no chromium: skipped")
        return 77
    os.makedirs(ARGS.out, exist_ok=True)
    program = unittest.main(argv=[sys.argv[0]] + rest, exit=False, verbosity=2)
    return 0 if program.result.wasSuccessful() else 1


if __name__ == "__main__":
    sys.exit(main())
