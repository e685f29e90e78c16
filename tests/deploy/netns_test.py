#!/usr/bin/env python3
"""A network partition and a coordinator crash, on real network namespaces.

The coordinator and two workers run as three hosts on one machine, each in
its own network namespace, the coordinator's joined to each worker's by a
veth pair:

    worker-1 10.201.1.2 --- 10.201.1.1 coordinator 10.201.2.1 --- 10.201.2.2 worker-2

The coordinator listens on 0.0.0.0 inside its namespace with a short lease
TTL; the client runs there too, against 127.0.0.1. Each step is checked:

  1. A sweep of 3R CLP points is submitted, two points a job, a few seconds a
     job on one thread; both workers (one thread, one job at a time) lease.
  2. Worker 1's link is cut (both ends of its veth down) while it runs a job.
     Its lease expires, worker 2 leases the job again under a new fencing
     token and completes it.
  3. The link comes back. Worker 1's late result is refused by its fencing
     token; the stored results of that job are worker 2's, one row a point;
     worker 1 goes back to work by itself.
  4. A second sweep is submitted and the coordinator is killed with SIGKILL
     while both workers run jobs, then restarted in the same namespace on the
     same port and database. The workers carry on by themselves (each stores
     results through the new process) and both sweeps complete.
  5. Every point of every sweep has exactly one result; every job is DONE.

Needs root and `ip netns`; exits 77 (skipped), saying why, without them.
Exits 0 on success and 1 on a failed check (128 + the signal when
interrupted), then prints the timeline, merged with the programs' logs; on
failure also the tails of the logs, and the work directory (database, logs)
is kept. CLPSWEEP_KEEP_WORKDIR=1 keeps it after a success too.

The namespaces carry the test's pid in their names, so parallel runs do not
collide. Processes are killed and namespaces removed on every exit, SIGINT
and SIGTERM included; the programs also get SIGKILL if the test itself dies,
and the namespaces of a run that was killed outright are removed by the next
run.
"""

import os
import re
import shutil
import signal
import sys
import time

import harness
from netns import Skip, Timeline, run_test

PORT = 7461        # private to the coordinator's namespace: no collision possible
LEASE_TTL = 3.0    # s; workers heartbeat every TTL/4
SUBNET = "10.201"  # worker i's link is SUBNET.i.0/24, private to the namespaces too
NS_PREFIX = "clpsweep-netns-"
WORKER_FLAGS = ["--threads", "1", "--jobs-per-thread", "1"]
# About 1 s a point on one thread of a 2020s x86 core, so 2 s or more a job:
# step 2 cuts a link 0.5 s into a job and needs the job still running then.
POINT = {"robots": [3], "resolver": "CLP", "cycles": 2500, "points_per_job": 2}
SWEEPS = [
    dict(POINT, name="netns-partition", r=1.0, rho={"start": 0.05, "stop": 0.2, "count": 32}),
    dict(POINT, name="netns-crash", r=1.5, rho={"values": [0.1, 0.15, 0.2, 0.25]}),
    # Submitted only if the sweeps ran out before the second worker came back
    # to the restarted coordinator.
    dict(POINT, name="netns-after-restart", r=2.0, rho={"values": [0.1, 0.15, 0.2, 0.25]}),
]


class Run:
    """Everything a run owns, released by cleanup() exactly once."""

    def __init__(self):
        self.net = None
        self.procs = []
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
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK,
                                   {signal.SIGINT, signal.SIGTERM, signal.SIGHUP})


# --- the database, read directly (server/SCHEMA.md) -------------------------

def job_row(db, job_id):
    row = harness.query(db, "SELECT state, attempts, lease_token, worker_id, lease_expires_at,"
                            " updated_at FROM jobs WHERE id = ?", job_id)[0]
    return dict(zip(("state", "attempts", "token", "worker", "expires", "updated"), row))


def current_leases(db, worker):
    """(job id, token, expires) of the worker's leases that are still current."""
    return harness.query(db, "SELECT id, lease_token, lease_expires_at FROM jobs WHERE"
                             " state = 'LEASED' AND worker_id = ? AND lease_expires_at > ?"
                             " ORDER BY id", worker, time.time())


def counter(db, name):
    return harness.query(db, "SELECT value FROM counters WHERE name = ?", name)[0][0]


def max_token(db):
    return harness.query(db, "SELECT coalesce(max(lease_token), 0) FROM jobs")[0][0]


def job_results(db, job_id):
    """(point key, result rows, status, computed_at) of each point of a job."""
    return harness.query(
        db, "SELECT p.point_key, count(r.point_id), max(r.status), max(r.computed_at)"
            " FROM jobs j JOIN sweep_points p ON p.sweep_id = j.sweep_id"
            " AND p.idx BETWEEN j.first_idx AND j.last_idx AND p.job_id = j.id"
            " LEFT JOIN results r ON r.point_id = p.point_id"
            " WHERE j.id = ? GROUP BY p.point_key ORDER BY p.point_key", job_id)


def done_since(db, worker, since):
    return harness.query(db, "SELECT count(*) FROM jobs WHERE state = 'DONE' AND worker_id = ?"
                             " AND updated_at > ?", worker, since)[0][0]


def check(condition, message):
    if not condition:
        raise AssertionError(message)


# --- the scenario --------------------------------------------------------------

def scenario(run, work, tl):
    net = run.net
    db = work.db
    coord = net.prefix(net.coord)
    local = f"127.0.0.1:{PORT}"
    names = {1: "worker-1", 2: "worker-2"}

    def sweep_state(sweep_id):
        return harness.status(work, local, sweep_id, prefix=coord)

    def start_server():
        server, port = harness.start_server(
            work, f"0.0.0.0:{PORT}", prefix=coord, extra=["--lease-ttl", str(LEASE_TTL)])
        run.procs.append(server)
        check(port == PORT, f"the coordinator bound port {port}, not {PORT}")
        return server

    # 1. The coordinator, two workers, a sweep.
    server = start_server()
    tl(f"coordinator up in {net.coord}, 0.0.0.0:{PORT}, lease TTL {LEASE_TTL:g} s")
    workers = {}
    for i in (1, 2):
        workers[i] = harness.start_worker(
            work, f"{net.coord_address(i)}:{PORT}", names[i], prefix=net.prefix(net.workers[i]),
            extra=WORKER_FLAGS)
        run.procs.append(workers[i])
    tl(f"workers up: worker-1 -> {net.coord_address(1)}, worker-2 -> {net.coord_address(2)}"
       ", one thread and one job each")
    first = harness.submit(work, local, SWEEPS[0], prefix=coord)
    sweep_ids = [first["sweep_id"]]
    tl(f"sweep {sweep_ids[0]} submitted: {first['points_total']} points,"
       f" {first['jobs_total']} jobs")
    for i in (1, 2):
        harness.wait_until(f"{names[i]} to lease a job", lambda: current_leases(db, names[i]), 60)
    tl("both workers hold leases")

    # 2. Cut worker 1's link in the middle of a job.
    seen = set()
    deadline = time.time() + 90
    while True:
        check(time.time() < deadline, "worker-1 never held one lease for half a second")
        leases = harness.wait_until("worker-1 to lease a job",
                                    lambda: [lease for lease in current_leases(db, names[1])
                                             if lease[1] not in seen], 60, period=0.05)
        job_id, token1, _ = leases[0]
        seen.add(token1)
        time.sleep(0.5)  # well inside a job of two seconds or more
        row = job_row(db, job_id)
        if row["state"] == "LEASED" and row["token"] == token1:
            break
    check(net.reachable(1), "worker-1 cannot reach the coordinator before the cut")
    expired_before = counter(db, "leases_expired")
    net.set_link(1, "down")
    t_cut = time.time()
    tl(f"worker-1's link cut, 0.5 s into job {job_id} (lease token {token1})")
    check(not net.reachable(1), "the coordinator's port is still reachable from worker-1's"
                                " namespace with its link down")
    check(net.reachable(2), "cutting worker-1's link cut worker-2's too")

    expiry1 = job_row(db, job_id)["expires"]
    frozen = None  # the expiry a second after the cut, when no heartbeat can be on its way

    def released():
        nonlocal expiry1, frozen
        row = job_row(db, job_id)
        if row["token"] != token1:
            return row
        expiry1 = row["expires"]
        if frozen is None and time.time() > t_cut + 1:
            frozen = expiry1
        check(frozen is None or expiry1 == frozen,
              f"worker-1's lease of job {job_id} was renewed after its link was cut")
        return None

    row = harness.wait_until(f"job {job_id} to be leased again", released, 90, period=0.05)
    check(row["worker"] == names[2],
          f"job {job_id} was leased again by {row['worker']}, not worker-2")
    check(row["token"] > token1, f"the new lease token {row['token']} is not above {token1}")
    token2 = row["token"]
    check(counter(db, "leases_expired") > expired_before,
          "counters.leases_expired did not grow")
    tl(f"lease {token1} of job {job_id} expired {expiry1 - t_cut:.1f} s after the cut;"
       f" worker-2 leased the job with token {token2}"
       f" (leases_expired {expired_before} -> {counter(db, 'leases_expired')})")

    row = harness.wait_until(f"job {job_id} to be completed by worker-2",
                             lambda: (lambda r: r if r["state"] == "DONE" else None)(
                                 job_row(db, job_id)), 90)
    check(row["worker"] == names[2] and row["token"] == token2,
          f"job {job_id} ended under {row['worker']} token {row['token']},"
          f" not worker-2 token {token2}")
    check(row["attempts"] == 2, f"job {job_id} was leased {row['attempts']} times, not 2")
    stored = job_results(db, job_id)
    check(stored, f"job {job_id} has no points")
    for key, rows, status, computed_at in stored:
        check(rows == 1, f"point {key[:12]} of job {job_id} has {rows} result rows")
        check(status != "FAILED", f"point {key[:12]} of job {job_id} is FAILED")
        check(computed_at >= expiry1,
              f"point {key[:12]} was stored at {computed_at:.3f}, before worker-1's lease"
              f" expired at {expiry1:.3f}: not by worker-2's lease")
    check(workers[1].alive(), "worker-1 exited while cut off")
    tl(f"job {job_id} DONE by worker-2 while worker-1 was still cut off;"
       f" {len(stored)} results stored after the old lease expired")

    # 3. Restore the link: the late result is refused.
    token_at_restore = max_token(db)
    net.set_link(1, "up")
    t_restore = time.time()
    tl(f"worker-1's link restored after {time.time() - t_cut:.1f} s")
    harness.wait_until("worker-1's namespace to reach the coordinator again",
                       lambda: net.reachable(1), 20)
    # The worker's channel has no keepalive: its connection, silent since the
    # cut, comes back at TCP's next retransmission, which backs off
    # exponentially from the cut (up to about twice the outage, 120 s at most).
    refusal = re.compile(rf"job {job_id}: (result refused|lease revoked, result dropped)")
    found = harness.wait_until(f"worker-1 to report its result for job {job_id} refused",
                               lambda: refusal.search(workers[1].text()), 180)
    t_refused = time.time()
    if found.group(1) == "result refused":
        server_line = re.search(rf"job {job_id} from worker-1: result refused: .*",
                                server.text())
        check(server_line, f"worker-1 says its result for job {job_id} was refused, the"
                           " coordinator's log does not")
        how = f"coordinator: '{server_line.group(0)}'"
    else:
        how = "a heartbeat after the restore reported the lease revoked"
    tl(f"worker-1's late result for job {job_id} refused {t_refused - t_restore:.1f} s after the"
       f" restore ({how})")
    check(job_results(db, job_id) == stored,
          f"the results of job {job_id} changed after worker-1's late result")
    check(job_row(db, job_id)["state"] == "DONE" and job_row(db, job_id)["token"] == token2,
          f"job {job_id} changed after worker-1's late result")
    # Worker-1 leases again by itself, unless worker-2 has leased every job
    # of the sweep by the time worker-1's channel is back (gRPC's reconnect
    # backoff can take 10 s after a cut): then the next step, which waits for
    # both workers to hold leases of a new sweep, is what shows it back.
    def back_or_drained():
        mine = [lease for lease in current_leases(db, names[1]) if lease[1] > token_at_restore]
        if mine:
            return ("back", mine)
        queued = harness.query(db, "SELECT count(*) FROM jobs WHERE sweep_id = ? AND"
                                   " state = 'QUEUED'", sweep_ids[0])[0][0]
        return ("drained", None) if queued == 0 else None

    how, back = harness.wait_until("worker-1 to lease a job again after the restore",
                                   back_or_drained, 90, period=0.1)
    if how == "back":
        tl(f"worker-1 back at work by itself: job {back[0][0]} (token {back[0][1]})")
    else:
        tl(f"sweep {sweep_ids[0]} had no job left for worker-1 when it came back;"
           " the next sweep must find it leasing")

    # 4. kill -9 the coordinator under load, restart it.
    second = harness.submit(work, local, SWEEPS[1], prefix=coord)
    sweep_ids.append(second["sweep_id"])
    tl(f"sweep {sweep_ids[1]} submitted: {second['points_total']} points,"
       f" {second['jobs_total']} jobs")
    in_hand = harness.wait_until(
        "both workers to hold leases",
        lambda: (lambda a, b: (a, b) if a and b else None)(current_leases(db, names[1]),
                                                           current_leases(db, names[2])),
        90, period=0.1)
    time.sleep(0.5)
    queued = harness.query(db, "SELECT count(*) FROM jobs WHERE state = 'QUEUED'")[0][0]
    check(queued >= 2, f"only {queued} jobs queued at the kill: too few to show both workers"
                       " carrying on (make the sweeps larger)")
    server.kill()
    t_kill = time.time()
    check(server.proc.returncode == -signal.SIGKILL,
          f"the coordinator ended with {server.proc.returncode}, not by SIGKILL")
    tl(f"coordinator killed with SIGKILL while worker-1 ran job {in_hand[0][0][0]} and worker-2"
       f" job {in_hand[1][0][0]} ({queued} jobs queued)")
    check(not net.reachable(2), "the coordinator's port still answers after SIGKILL")
    time.sleep(1.0)
    os.rename(work.file("server.log"), work.file("server-killed.log"))
    server = start_server()
    t_restart = time.time()
    tl(f"coordinator restarted on port {PORT} and the same database,"
       f" {t_restart - t_kill:.1f} s after the kill")
    # gRPC's reconnect backoff can keep a worker away for seconds after the
    # restart (its connection attempts back off while the coordinator is
    # down, up to the worker's 5 s), and the other could run every job left
    # by then. So the first
    # worker back is paused with SIGSTOP until the late one has stored a
    # result too: the queued jobs, and those whose paused leases expire, are
    # left for it. Only if the sweeps ran out first is a small one submitted.
    def stored(i):
        return done_since(db, names[i], t_restart) > 0

    early = harness.wait_until("a worker to store a result through the restarted coordinator",
                               lambda: next((i for i in (1, 2) if stored(i)), None), 120,
                               period=0.1)
    tl(f"{names[early]} stored a result through the restarted coordinator")
    late = 3 - early
    if not stored(late):
        workers[early].signal(signal.SIGSTOP)
        tl(f"{names[early]} paused (SIGSTOP) to leave the jobs to {names[late]}")

        def stored_or_drained():
            if stored(late):
                return "stored"
            open_jobs = harness.query(db, "SELECT count(*) FROM jobs WHERE state IN"
                                          " ('QUEUED', 'LEASED')")[0][0]
            return "drained" if open_jobs == 0 else None

        how = harness.wait_until(f"{names[late]} to store a result through the restarted"
                                 " coordinator", stored_or_drained, 120, period=0.1)
        if how == "drained":
            third = harness.submit(work, local, SWEEPS[2], prefix=coord)
            sweep_ids.append(third["sweep_id"])
            tl(f"no job was left for {names[late]} when it came back; sweep {sweep_ids[2]}"
               f" submitted: {third['points_total']} points")
            harness.wait_until(f"{names[late]} to store a result through the restarted"
                               " coordinator", lambda: stored(late), 120)
        workers[early].signal(signal.SIGCONT)
        tl(f"{names[late]} stored a result through the restarted coordinator;"
           f" {names[early]} resumed (SIGCONT)")
    else:
        tl(f"{names[late]} stored a result through the restarted coordinator")
    for sweep_id in sweep_ids:
        final = harness.wait_until(
            f"sweep {sweep_id} to finish",
            lambda: (lambda s: s if s["state"] in ("DONE", "FAILED", "CANCELLED") else None)(
                sweep_state(sweep_id)), 180, period=0.5)
        check(final["state"] == "DONE" and final["points_failed"] == 0,
              f"sweep {sweep_id} ended {final['state']} with {final['points_failed']} failed"
              f" points")
        tl(f"sweep {sweep_id} DONE: {final['points_done']}/{final['points_total']} points")

    # 5. Nothing lost, nothing twice.
    for sweep_id in sweep_ids:
        points = harness.check_every_point_once(db, sweep_id)
        tl(f"sweep {sweep_id}: each of its {points} points has exactly one result")
    releases = harness.query(db, "SELECT id, attempts, worker_id FROM jobs WHERE attempts > 1"
                                 " ORDER BY id")
    tl(f"leases expired over the run: {counter(db, 'leases_expired')};"
       f" jobs leased more than once: {releases}")
    for i in (1, 2):
        check(workers[i].alive(), f"{names[i]} exited during the run:\n{workers[i].text()}")

    # Everyone stops cleanly on SIGTERM.
    for i in (1, 2):
        code = workers[i].stop(timeout=30)
        check(code == 0, f"{names[i]} ended with {code} on SIGTERM")
    code = server.stop(timeout=30)
    check(code == 0, f"the coordinator ended with {code} on SIGTERM")
    tl("workers and coordinator stopped on SIGTERM, exit status 0")


def main():
    if os.geteuid() != 0:
        harness.skip("network namespaces need root")
    if shutil.which("ip") is None:
        harness.skip("no `ip` command (iproute2)")
    run = Run()
    tl = Timeline()

    def body(work):
        tl(f"namespaces {run.net.coord}, {run.net.workers[1]}, {run.net.workers[2]}")
        scenario(run, work, tl)

    return run_test(run, tl, "netns_test", NS_PREFIX, SUBNET, PORT, "clpsweep-netns-", body,
                    "logs and database")


if __name__ == "__main__":
    sys.exit(main())
