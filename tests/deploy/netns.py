"""Network namespaces for the deploy tests that run the coordinator and its
workers as hosts of their own on one machine, and the timeline those tests
print. The coordinator's namespace is joined to each worker's by a veth
pair, which a test can cut and restore like a cable:

    worker-i  S.i.2 --- S.i.1  coordinator      (S: the subnet given)

Namespaces carry the test's pid in their names (PREFIX PID-...), so parallel
runs do not collide, and a run that was killed outright has its namespaces
removed by the next (remove_stale_namespaces). Needs root and `ip netns`.
"""

import atexit
import datetime
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import traceback

import harness

# The programs die with the test, even when it is killed with SIGKILL.
DEATHSIG = ["setpriv", "--pdeathsig", "KILL", "--"] if shutil.which("setpriv") else []


class Skip(Exception):
    pass


class Timeline:
    """Events with the seconds since the start, logged as they happen."""

    def __init__(self):
        self.start = time.monotonic()
        self.wall = time.time()
        self.events = []

    def __call__(self, text):
        t = time.monotonic() - self.start
        self.events.append((t, text))
        harness.log(f"[{t:6.1f} s]", text)

    def now(self):
        return time.monotonic() - self.start

    def dump(self, work=None):
        """Prints the events, merged with the lines of the programs' logs
        (marked with the log's name)."""
        events = [(t, "", text) for t, text in self.events]
        for name, t, text in log_lines(work) if work else []:
            events.append((t - self.wall, f"[{name}] ", text))
        print("timeline (seconds since the start; [log] lines are the programs' own):", flush=True)
        for t, source, text in sorted(events, key=lambda e: e[0]):
            print(f"  {t:6.1f} s  {source}{text}", flush=True)


LOG_LINE = re.compile(r"([IWE]) (\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3})Z [\w-]+: (.*)")


def log_lines(work):
    """(log name, Unix time, text) of every line the programs logged."""
    lines = []
    for name in sorted(os.listdir(work.path)):
        if not name.endswith(".log"):
            continue
        with open(work.file(name), errors="replace") as f:
            for line in f:
                m = LOG_LINE.match(line)
                if m:
                    t = datetime.datetime.strptime(m.group(2), "%Y-%m-%dT%H:%M:%S.%f")
                    t = t.replace(tzinfo=datetime.timezone.utc).timestamp()
                    lines.append((name[:-len(".log")], t, f"{m.group(1)} {m.group(3)}"))
    return lines


def ip(*args, check=True):
    done = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    if check and done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)} failed: {done.stderr.strip()}")
    return done


def namespaces():
    return [line.split()[0] for line in ip("netns", "list").stdout.splitlines() if line.strip()]


def remove_namespace(ns):
    """Kills whatever still runs in `ns`, then deletes it (and so its veths)."""
    pids = [int(p) for p in ip("netns", "pids", ns, check=False).stdout.split()]
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    deadline = time.time() + 10
    while any(os.path.exists(f"/proc/{pid}") for pid in pids) and time.time() < deadline:
        time.sleep(0.05)
    ip("netns", "del", ns, check=False)


def test_running(pid, script):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return script.encode() in f.read()
    except OSError:
        return False


def remove_stale_namespaces(prefix, script):
    """Removes the namespaces named `prefix`PID-... of earlier runs of the
    test `script` (its file name) that died."""
    for ns in namespaces():
        m = re.fullmatch(re.escape(prefix) + r"(\d+)-\w+", ns)
        if m and int(m.group(1)) != os.getpid() and not test_running(int(m.group(1)), script):
            harness.log(f"removing namespace {ns} of a run that died")
            remove_namespace(ns)


class Network:
    """The coordinator's namespace and one per worker, each worker's joined to
    the coordinator's by its own veth pair: worker i's link is
    `subnet`.i.0/24, and the coordinator listens on `port` in its own."""

    def __init__(self, prefix, tag, subnet, port, workers=2):
        self.coord = f"{prefix}{tag}-coord"
        self.workers = {i: f"{prefix}{tag}-w{i}" for i in range(1, workers + 1)}
        self.subnet = subnet
        self.port = port
        self.made = []

    def build(self):
        try:
            ip("netns", "add", self.coord)
        except RuntimeError as e:
            raise Skip(f"`ip netns add` fails here: {e}")
        self.made.append(self.coord)
        for ns in self.workers.values():
            ip("netns", "add", ns)
            self.made.append(ns)
        for ns in self.made:
            ip("-n", ns, "link", "set", "lo", "up")
        for i, ns in self.workers.items():
            # Both ends are made inside their namespaces: none ever exists in
            # the root namespace, so none can be left there.
            ip("link", "add", f"to-worker{i}", "netns", self.coord, "type", "veth",
               "peer", "name", "to-coord", "netns", ns)
            ip("-n", self.coord, "addr", "add", f"{self.coord_address(i)}/24",
               "dev", f"to-worker{i}")
            ip("-n", ns, "addr", "add", f"{self.subnet}.{i}.2/24", "dev", "to-coord")
            self.set_link(i, "up")

    def coord_address(self, i):
        return f"{self.subnet}.{i}.1"

    def set_link(self, i, state):
        """Brings both ends of worker i's link up or down, as when its cable
        is pulled or plugged back."""
        ip("-n", self.coord, "link", "set", f"to-worker{i}", state)
        ip("-n", self.workers[i], "link", "set", "to-coord", state)

    def prefix(self, ns):
        return ["ip", "netns", "exec", ns, *DEATHSIG]

    def reachable(self, i):
        """Whether a TCP connection from worker i's namespace to the
        coordinator's port gets through."""
        code = ("import socket, sys\n"
                "socket.create_connection((sys.argv[1], int(sys.argv[2])), timeout=2).close()")
        done = subprocess.run(["ip", "netns", "exec", self.workers[i], sys.executable, "-c", code,
                               self.coord_address(i), str(self.port)],
                              capture_output=True, timeout=20)
        return done.returncode == 0

    def destroy(self):
        for ns in reversed(self.made):
            remove_namespace(ns)
        self.made.clear()


def on_signal(signum, _frame):
    raise SystemExit(128 + signum)


def tails(work, lines=30):
    for name in sorted(os.listdir(work.path)):
        if name.endswith(".log"):
            text = open(work.file(name), errors="replace").read().splitlines()
            print(f"--- {name} (last {min(lines, len(text))} of {len(text)} lines)")
            print("\n".join(text[-lines:]), flush=True)


def run_test(run, tl, script, ns_prefix, subnet, port, workdir_prefix, scenario, kept,
             passed=""):
    """What every namespace test does around its scenario: the namespaces
    built (run.net) and a work folder made, scenario(work) run, then
    everything torn down, a failure told with the programs' log tails and
    the timeline, no namespace left behind, the folder kept on failure (or
    with CLPSWEEP_KEEP_WORKDIR). `run.cleanup()` undoes what the scenario
    set up. Returns the exit status; a Skip raised inside skips the test."""
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGHUP, on_signal)
    atexit.register(run.cleanup)
    work = None
    skipped = None
    outcome = 1
    try:
        remove_stale_namespaces(ns_prefix, script)
        run.net = Network(ns_prefix, os.getpid(), subnet, port)
        run.net.build()
        work = harness.Workdir(workdir_prefix)
        scenario(work)
        outcome = 0
    except Skip as e:
        skipped = str(e)
    except AssertionError as e:
        print(f"FAILED: {e}", flush=True)
    except KeyboardInterrupt:
        print("INTERRUPTED by SIGINT", flush=True)
        outcome = 128 + signal.SIGINT
    except SystemExit as e:  # from on_signal
        print(f"INTERRUPTED by signal {e.code - 128}", flush=True)
        outcome = e.code
    except Exception:
        traceback.print_exc()
    finally:
        run.cleanup()
    if skipped:
        harness.skip(skipped)
    if outcome != 0 and work:
        tails(work)
    tl.dump(work)
    left = [ns for ns in namespaces() if ns.startswith(f"{ns_prefix}{os.getpid()}-")]
    if left:
        print(f"FAILED: namespaces left behind: {left}", flush=True)
        outcome = outcome or 1
    if outcome == 0:
        print(f"PASSED in {tl.now():.0f} s{passed}", flush=True)
    if outcome == 0 and not os.environ.get("CLPSWEEP_KEEP_WORKDIR"):
        shutil.rmtree(work.path, ignore_errors=True)
    elif work:
        print(f"{kept} in {work.path}", flush=True)
    return outcome
