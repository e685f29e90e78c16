#!/usr/bin/env python3
"""A sweep under chaos: kills, a full disk and cut links, at random moments,
and every point stored exactly once with the bits of a fault-free run.

A fault-free reference runs first: `clpsweep run` of the sweep (an embedded
coordinator and a local worker). Then the same sweep runs on a coordinator
and two workers, each in a network namespace of its own (tests/deploy/netns.py),
the coordinator's database on a small tmpfs of its own, while the test,
from a seeded random schedule (CLPSWEEP_CHAOS_SEED, printed), every second
or two:
  - kills the coordinator with SIGKILL and restarts it on the same file;
  - kills a worker with SIGKILL and starts it again;
  - fills the tmpfs under the database to the last byte, holds it full for
    a while (every write the coordinator tries fails: SQLITE_FULL), then
    frees it;
  - cuts a worker's link (both ends of its veth down) and restores it.
Each kind of fault comes once in the first rounds, then at random, until
the sweep is DONE or the time bound runs out. At the end:
  - every point of the sweep has exactly one result, none FAILED, every job
    DONE, and no key is stored twice;
  - every result (every column but computed_at) and every per-joint row is
    the reference's, bit for bit;
and the counts are printed: kills, disk fills and the writes they refused,
link cuts, results refused (stale leases, a full disk), worker retries,
leases expired, jobs leased more than once, points.

Needs root (namespaces, mount) and `ip netns`; exits 77 (skipped), saying
why, without them. Exits 0 on success, 1 on a failed check; the work
directory is kept on failure (CLPSWEEP_KEEP_WORKDIR=1 keeps it always).
"""

import errno
import json
import os
import random
import re
import shutil
import signal
import sqlite3
import struct
import subprocess
import sys
import time

import harness
from netns import Skip, Timeline, run_test

PORT = 7461
LEASE_TTL = 2.0    # s; workers heartbeat every TTL/4
# Leases of a job before its points are stored FAILED. The faults come every 0.5 to 2 s and
# each can cost every job in flight its lease; on a loaded machine a job of 0.2 s can lose
# three in a row (the default), which is the retry limit working, not a lost point. The
# promise tested here is that nothing is lost or doubled, so the limit is set out of reach.
MAX_ATTEMPTS = 100  # the server's most
SUBNET = "10.202"  # apart from netns_test's
NS_PREFIX = "clpsweep-chaos-"
DISK_MB = 64       # the tmpfs under the database
WORKER_FLAGS = ["--threads", "1", "--jobs-per-thread", "1"]
# 2 robots x 30 r x 5 rho = 300 points of 0.05 to 0.1 s each, two a job: a fault-free
# run of 15 to 30 s on two threads, long enough for a few dozen faults.
SWEEP = {"name": "chaos", "robots": [3, 4], "resolver": "CLP",
         "r": {"start": 0.5, "stop": 2.3, "count": 30},
         "rho": {"values": [0.1, 0.15, 0.2, 0.25, 0.3]},
         "cycles": 200, "transient_cycles": 2, "points_per_job": 2}
TIME_BOUND_S = 240  # for the chaotic run, faults and all
FAULTS = ("kill-coordinator", "kill-worker", "fill-disk", "cut-link")


def check(condition, message):
    if not condition:
        raise AssertionError(message)


class Run:
    """Everything a run owns, released by cleanup() exactly once."""

    def __init__(self):
        self.net = None
        self.procs = []
        self.mount = None
        self.cleaned = False

    def cleanup(self):
        if self.cleaned:
            return
        self.cleaned = True
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM, signal.SIGHUP})
        try:
            for p in self.procs:
                if p.alive():
                    p.kill()
            if self.net:
                self.net.destroy()
            if self.mount:
                subprocess.run(["umount", "-l", self.mount], capture_output=True, timeout=30)
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK,
                                   {signal.SIGINT, signal.SIGTERM, signal.SIGHUP})


# --- results, compared bit for bit ---------------------------------------------

def bits(value):
    """A column's value as exact bytes: a float's IEEE bits, so -0.0 != 0.0."""
    if isinstance(value, float):
        return b"f" + struct.pack("<d", value)
    if isinstance(value, int):
        return b"i" + str(value).encode()
    if isinstance(value, str):
        return b"s" + value.encode()
    if value is None:
        return b"n"
    return b"b" + bytes(value)


def results_of(db, sweep_id):
    """{point key: (results row, result_joints rows)} of the sweep, every
    column but computed_at, as exact bytes (columns by name, so a schema with
    more columns compares them too)."""
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=30) as c:
        points = c.execute("SELECT point_key, point_id FROM sweep_points WHERE sweep_id = ?",
                           (sweep_id,)).fetchall()
        out = {}
        # The point id is where the file keeps a result, not part of it.
        kept = ("computed_at", "point_id")
        for key, point_id in points:
            cur = c.execute("SELECT * FROM results WHERE point_id = ?", (point_id,))
            names = [d[0] for d in cur.description]
            rows = cur.fetchall()
            check(len(rows) == 1, f"point {key[:12]}: {len(rows)} result rows")
            result = tuple((n, bits(v)) for n, v in zip(names, rows[0]) if n not in kept)
            cur = c.execute("SELECT * FROM result_joints WHERE point_id = ? ORDER BY joint",
                            (point_id,))
            names = [d[0] for d in cur.description]
            joints = tuple(tuple((n, bits(v)) for n, v in zip(names, row) if n not in kept)
                           for row in cur)
            out[key] = (result, joints)
        return out


# --- the chaos -------------------------------------------------------------------

class Chaos:
    def __init__(self, run, work, tl, rng):
        self.run, self.work, self.tl, self.rng = run, work, tl, rng
        self.net = run.net
        self.local = f"127.0.0.1:{PORT}"
        self.server = None
        self.workers = {}
        self.generation = {1: 0, 2: 0}
        self.counts = {"coordinator kills": 0, "worker kills": 0, "disk fills": 0,
                       "link cuts": 0, "coordinator starts refused": 0}
        self.filler = os.path.join(run.mount, "filler")

    def client(self, *args, timeout=30):
        return harness.client(self.work, self.local, *args, prefix=self.net.prefix(self.net.coord),
                              timeout=timeout)

    def start_server(self):
        """Starts the coordinator, again and again while it cannot (its file
        on a full disk, say), for up to 60 s."""
        deadline = time.time() + 60
        while True:
            try:
                self.server, port = harness.start_server(
                    self.work, f"0.0.0.0:{PORT}", prefix=self.net.prefix(self.net.coord),
                    extra=["--lease-ttl", str(LEASE_TTL),
                           "--max-attempts", str(MAX_ATTEMPTS)], timeout=30)
                self.run.procs.append(self.server)
                check(port == PORT, f"the coordinator bound port {port}")
                return
            except RuntimeError as e:
                self.counts["coordinator starts refused"] += 1
                check(time.time() < deadline, f"the coordinator would not start: {e}")
                time.sleep(0.5)

    def start_worker(self, i):
        self.generation[i] += 1
        name = f"worker-{i}.{self.generation[i]}"
        self.workers[i] = harness.start_worker(
            self.work, f"{self.net.coord_address(i)}:{PORT}", name,
            prefix=self.net.prefix(self.net.workers[i]), extra=WORKER_FLAGS)
        self.run.procs.append(self.workers[i])

    def status(self, sweep_id):
        try:
            return json.loads(self.client("status", str(sweep_id), "--json", timeout=20))
        except (RuntimeError, subprocess.TimeoutExpired):
            return None  # the coordinator is away, or its disk full

    def fault(self, kind):
        rng, tl = self.rng, self.tl
        if kind == "kill-coordinator":
            self.server.kill()
            self.counts["coordinator kills"] += 1
            pause = rng.uniform(0, 1.5)
            tl(f"coordinator killed (SIGKILL); restart in {pause:.1f} s")
            time.sleep(pause)
            self.start_server()
            tl("coordinator restarted on the same file")
        elif kind == "kill-worker":
            i = rng.choice((1, 2))
            self.workers[i].kill()
            self.counts["worker kills"] += 1
            pause = rng.uniform(0, 1.5)
            tl(f"worker-{i}.{self.generation[i]} killed (SIGKILL); a new one in {pause:.1f} s")
            time.sleep(pause)
            self.start_worker(i)
        elif kind == "fill-disk":
            held = rng.uniform(1, 3)
            written = 0
            try:
                with open(self.filler, "wb") as f:
                    chunk = b"\0" * (1 << 20)
                    while True:
                        f.write(chunk)
                        f.flush()
                        written += len(chunk)
            except OSError as e:
                check(e.errno == errno.ENOSPC, f"filling the disk: {e}")
            # The last bytes, less than a chunk.
            try:
                with open(self.filler, "ab") as f:
                    while True:
                        f.write(b"\0" * 4096)
                        f.flush()
                        written += 4096
            except OSError:
                pass
            self.counts["disk fills"] += 1
            tl(f"disk under the database full ({written >> 20} MiB of filler); held {held:.1f} s")
            time.sleep(held)
            os.unlink(self.filler)
            tl("disk freed")
        elif kind == "cut-link":
            i = rng.choice((1, 2))
            down = rng.uniform(1, 4)
            self.net.set_link(i, "down")
            self.counts["link cuts"] += 1
            tl(f"worker-{i}'s link cut for {down:.1f} s")
            time.sleep(down)
            self.net.set_link(i, "up")
            tl(f"worker-{i}'s link restored")


def log_count(work, pattern, names):
    n = 0
    for name in os.listdir(work.path):
        if name.endswith(".log") and any(name.startswith(p) for p in names):
            with open(work.file(name), errors="replace") as f:
                n += sum(1 for line in f if re.search(pattern, line))
    return n


def scenario(run, work, tl, rng):
    # The fault-free reference.
    spec = work.write("sweep.json", json.dumps(SWEEP))
    reference = os.path.join(work.path, "reference")
    t0 = time.time()
    done = subprocess.run([harness.CLIENT, "run", spec, "--out", reference, "--threads", "2"],
                          capture_output=True, text=True, timeout=600)
    check(done.returncode == 0, f"the reference run failed:\n{done.stderr}")
    want = results_of(os.path.join(reference, "clpsweep.db"), 1)
    tl(f"fault-free reference: {len(want)} points in {time.time() - t0:.1f} s")

    # The chaotic run.
    chaos = Chaos(run, work, tl, rng)
    work.db = os.path.join(run.mount, "clpsweep.db")
    chaos.start_server()
    for i in (1, 2):
        chaos.start_worker(i)
    submitted = json.loads(chaos.client("submit", spec, "--json"))
    sweep_id = submitted["sweep_id"]
    tl(f"sweep {sweep_id} submitted: {submitted['points_total']} points,"
       f" {submitted['jobs_total']} jobs; two workers, lease TTL {LEASE_TTL:g} s")
    schedule = list(FAULTS)
    rng.shuffle(schedule)
    deadline = time.time() + TIME_BOUND_S
    final = None
    while True:
        check(time.time() < deadline, f"the sweep did not finish in {TIME_BOUND_S} s")
        # Only the test ends a program; one that exits by itself is a failure.
        for p in [chaos.server, *chaos.workers.values()]:
            check(p.alive(), f"{' '.join(p.argv[-8:])} exited by itself:\n{p.text()[-2000:]}")
        status = chaos.status(sweep_id)
        if status and status["state"] in ("DONE", "FAILED", "CANCELLED"):
            final = status
            break
        time.sleep(rng.uniform(0.5, 2.0))
        kind = schedule.pop(0) if schedule else rng.choice(FAULTS)
        chaos.fault(kind)
    tl(f"sweep {sweep_id} {final['state']}: {final['points_done']}/{final['points_total']}"
       f" points, {final['points_failed']} failed")
    check(final["state"] == "DONE" and final["points_failed"] == 0,
          f"sweep {sweep_id} ended {final['state']} with {final['points_failed']} failed points")

    # Stop everyone; the file is read when no one writes it.
    for i in (1, 2):
        chaos.workers[i].stop(timeout=30)
    code = chaos.server.stop(timeout=30)
    check(code == 0, f"the coordinator ended with {code} on SIGTERM")
    points = harness.check_every_point_once(work.db, sweep_id)
    got = results_of(work.db, sweep_id)
    check(set(got) == set(want), "the sweep's point keys differ from the reference's")
    differing = [k for k in want if got[k] != want[k]]
    check(not differing, f"{len(differing)} points differ from the fault-free run, e.g."
                         f" {differing[:3]}")
    tl(f"each of the {points} points stored once, bit for bit the fault-free run's")

    counter = harness.query(work.db, "SELECT value FROM counters WHERE name = 'leases_expired'")
    releases = harness.query(work.db, "SELECT count(*) FROM jobs WHERE sweep_id = ? AND"
                                      " attempts > 1", sweep_id)[0][0]
    counts = dict(chaos.counts)
    counts["results refused by the coordinator"] = log_count(work, r"result refused",
                                                             ["server"])
    counts["of those, for a full disk"] = log_count(work, r"result refused.*full", ["server"])
    counts["results dropped by workers (stale lease)"] = log_count(
        work, r"(result refused|lease revoked)", ["worker"])
    counts["worker retries (coordinator away)"] = log_count(work, r"retrying", ["worker"])
    counts["leases expired"] = counter[0][0]
    counts["jobs leased more than once"] = releases
    counts["points"] = points
    print("chaos counts: " + json.dumps(counts), flush=True)
    for kind, key in (("kill-coordinator", "coordinator kills"),
                      ("kill-worker", "worker kills"), ("fill-disk", "disk fills"),
                      ("cut-link", "link cuts")):
        check(counts[key] >= 1, f"no {kind} happened")


def main():
    if os.geteuid() != 0:
        harness.skip("network namespaces and a tmpfs need root")
    if shutil.which("ip") is None:
        harness.skip("no `ip` command (iproute2)")
    seed = int(os.environ.get("CLPSWEEP_CHAOS_SEED") or time.time_ns() % 1000000)
    rng = random.Random(seed)
    run = Run()
    tl = Timeline()
    tl(f"seed {seed} (CLPSWEEP_CHAOS_SEED={seed} repeats this schedule)")

    def body(work):
        disk = work.file("disk")
        os.mkdir(disk)
        mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={DISK_MB}m", "tmpfs", disk],
                                 capture_output=True, text=True, timeout=30)
        if mounted.returncode != 0:
            raise Skip(f"cannot mount a tmpfs: {mounted.stderr.strip()}")
        run.mount = disk
        tl(f"namespaces {run.net.coord}, {run.net.workers[1]}, {run.net.workers[2]};"
           f" the database on a {DISK_MB} MiB tmpfs")
        scenario(run, work, tl, rng)

    return run_test(run, tl, "chaos_test", NS_PREFIX, SUBNET, PORT, "clpsweep-chaos-", body,
                    "logs and databases", passed=f" (seed {seed})")


if __name__ == "__main__":
    sys.exit(main())
