"""Shared pieces of the deploy tests: real clpsweep processes, started the way
an operator starts them, and the checks every fault test ends with.

The binaries come from $CLPSWEEP_SERVER_BIN, $CLPSWEEP_WORKER_BIN and
$CLPSWEEP_CLIENT_BIN (set by CTest). Each test works in a fresh temporary
directory holding the database, the two token files and every log.
"""

import json
import os
import secrets
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time

SKIP = 77  # CTest's SKIP_RETURN_CODE for these tests


def skip(reason):
    print(f"SKIPPED: {reason}", flush=True)
    sys.exit(SKIP)


def log(*parts):
    print(time.strftime("%H:%M:%S"), *parts, flush=True)


def binary(name):
    path = os.environ.get(name)
    if not path or not os.access(path, os.X_OK):
        raise SystemExit(f"${name} must name the built binary (got {path!r})")
    return path


SERVER = binary("CLPSWEEP_SERVER_BIN")
WORKER = binary("CLPSWEEP_WORKER_BIN")
CLIENT = binary("CLPSWEEP_CLIENT_BIN")


class Workdir:
    """A temporary directory with fresh client and worker tokens."""

    def __init__(self, prefix):
        self.path = tempfile.mkdtemp(prefix=prefix)
        os.chmod(self.path, 0o755)
        self.client_token = self.write("client.token", secrets.token_hex(16), 0o600)
        self.worker_token = self.write("worker.token", secrets.token_hex(16), 0o600)
        self.db = self.file("clpsweep.db")

    def file(self, name):
        return os.path.join(self.path, name)

    def write(self, name, text, mode=0o644):
        path = self.file(name)
        with open(path, "w") as f:
            f.write(text)
        os.chmod(path, mode)
        return path


class Process:
    """A child process whose stdout and stderr go to a log file."""

    def __init__(self, argv, log_path, prefix=()):
        self.argv = list(prefix) + list(argv)
        self.log_path = log_path
        self.log = open(log_path, "ab")
        self.proc = subprocess.Popen(self.argv, stdout=self.log, stderr=subprocess.STDOUT,
                                     start_new_session=True)

    def alive(self):
        return self.proc.poll() is None

    def signal(self, sig):
        if self.alive():
            os.killpg(self.proc.pid, sig)

    def kill(self):
        self.signal(signal.SIGKILL)
        self.proc.wait()

    def stop(self, timeout=15):
        self.signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            return None

    def text(self):
        with open(self.log_path, "rb") as f:
            return f.read().decode(errors="replace")


def start_server(work, listen, prefix=(), extra=(), timeout=30):
    """Starts clpsweep-server on `listen` and returns (process, port) once it
    prints the port it bound."""
    argv = [SERVER, "--listen", listen, "--db", work.db,
            "--client-token-file", work.client_token,
            "--worker-token-file", work.worker_token, *extra]
    p = Process(argv, work.file("server.log"), prefix)
    deadline = time.time() + timeout
    while time.time() < deadline:
        for line in p.text().splitlines():
            if line.startswith("listening "):
                return p, int(line.split()[1])
        if not p.alive():
            raise RuntimeError(f"clpsweep-server exited:\n{p.text()}")
        time.sleep(0.05)
    p.kill()
    raise RuntimeError(f"clpsweep-server did not start in {timeout} s:\n{p.text()}")


def start_worker(work, address, name, prefix=(), extra=()):
    argv = [WORKER, "--coordinator", address, "--token-file", work.worker_token,
            "--worker-id", name, *extra]
    return Process(argv, work.file(f"{name}.log"), prefix)


def client(work, address, *args, prefix=(), timeout=60):
    """Runs `clpsweep ARGS --server ADDRESS`; returns stdout, raising with
    stderr on failure."""
    argv = list(prefix) + [CLIENT, *args, "--server", address,
                           "--token-file", work.client_token]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed ({done.returncode}):\n{done.stderr}")
    return done.stdout


def submit(work, address, spec, prefix=()):
    """Submits a sweep spec (a dict); returns its status as a dict."""
    path = work.write(f"spec-{time.time_ns()}.json", json.dumps(spec))
    return json.loads(client(work, address, "submit", path, "--json", prefix=prefix))


def status(work, address, sweep_id, prefix=()):
    return json.loads(client(work, address, "status", str(sweep_id), "--json", prefix=prefix,
                             timeout=20))


def wait_until(what, predicate, timeout, period=0.2):
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(period)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def query(db, sql, *args):
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=10) as c:
        return c.execute(sql, args).fetchall()


def check_every_point_once(db, sweep_id):
    """Every point of the sweep has exactly one stored, non-FAILED result,
    every job of it ended DONE, and no key is stored twice."""
    points = query(db, "SELECT count(*) FROM sweep_points WHERE sweep_id = ?", sweep_id)[0][0]
    stored = query(db, "SELECT count(*) FROM sweep_points p JOIN results r "
                       "ON r.point_id = p.point_id WHERE p.sweep_id = ? "
                       "AND r.status != 'FAILED'", sweep_id)[0][0]
    jobs = query(db, "SELECT state, count(*) FROM jobs WHERE sweep_id = ? GROUP BY state",
                 sweep_id)
    keys = query(db, "SELECT count(*), count(DISTINCT point_key) FROM results")[0]
    assert points > 0, "the sweep has no points"
    assert stored == points, f"{stored} of {points} points have a result"
    assert keys[0] == keys[1], f"{keys[0]} result rows for {keys[1]} keys"
    assert all(state in ("DONE", "CANCELLED") for state, _ in jobs), f"jobs by state: {jobs}"
    return points
