#!/usr/bin/env python3
"""clpsweep workers as Slurm jobs, through deploy/slurm/clpsweep-worker.sbatch.

A single-node Slurm cluster (slurm_cluster.py) runs the project's batch
script exactly as a user submits it, against a coordinator on 127.0.0.1 with
a short lease TTL. Each worker is one array task of one CPU, one thread.

  1. A sweep of 3R CLP points, one point a job, a few seconds a point, is
     run by an array of two tasks side by side. It completes with every point
     stored once, and both array tasks took part under the worker ids the
     script gives (slurm-JOBID-TASK-HOST).
  2. A second sweep is submitted to the same two workers. Once both hold
     leases, each is stopped one of the two ways Slurm stops a job:
       - task 1 gets SIGTERM on its batch shell alone (`scancel --batch
         --signal=TERM`, what --signal=B:TERM does ahead of the time limit).
         The script passes it on to the worker, once: the worker takes no
         more leases, finishes the jobs in hand within its grace period and
         exits 0, so the Slurm job ends COMPLETED.
       - task 2 is cancelled (`scancel`: SIGTERM to every process of the job,
         SIGKILL after KillWait, well inside the worker's grace period). Its
         leases expire after the TTL.
     A second array of two tasks (elastic capacity) leases the expired jobs
     again under new fencing tokens, and the sweep completes with every point
     stored once; each of those jobs shows a second attempt.

Needs root and the Slurm and munge packages; exits 77 (skipped) with the
reason without them. Exits 0 on success, 1 on a failed check (with the logs).
Jobs are cancelled, daemons stopped and temporary files removed on every
exit, SIGINT and SIGTERM included.
"""

import os
import re
import shutil
import signal
import socket
import sys
import time
import traceback

import harness
from slurm_cluster import SlurmCluster, SlurmUnavailable

LEASE_TTL = 3.0  # s
KILL_WAIT = 2    # s from SIGTERM to SIGKILL on scancel
GRACE = 60       # s a stopped worker has to finish the jobs in hand
POINT = {"robots": [3], "resolver": "CLP", "cycles": 2000, "transient_cycles": 2,
         "points_per_job": 1}
R_AXIS = {"start": 0.8, "stop": 2.3, "count": 16}
SWEEP_1 = dict(POINT, name="slurm-array", r=R_AXIS, rho=0.1)
# Twice longer points, as many as the two workers lease: the cancelled
# worker must still hold unfinished jobs when SIGKILL comes, which on a
# loaded machine can be seconds after KillWait (a job of 2,000 cycles is
# about a second on the reference machine).
SWEEP_2 = dict(POINT, name="slurm-cancel", r=dict(R_AXIS, count=8), rho=0.15, cycles=4000)
DEATHSIG = ["setpriv", "--pdeathsig", "KILL", "--"] if shutil.which("setpriv") else []
WORKER_ID = re.compile(r"^slurm-(\d+)-(\d+)-(.+)$")


class Timeline:
    def __init__(self):
        self.start = time.monotonic()
        self.marks = []

    def __call__(self, text):
        t = time.monotonic() - self.start
        self.marks.append((t, text))
        harness.log(f"[{t:6.1f} s]", text)


def check(condition, message):
    if not condition:
        raise AssertionError(message)


def on_signal(signum, _frame):
    raise SystemExit(f"stopped by signal {signum}")


def leases(db, sweep_id):
    """{worker_id: [(job_id, lease_token), ...]} of the sweep's LEASED jobs."""
    held = {}
    for job, token, worker in harness.query(
            db, "SELECT id, lease_token, worker_id FROM jobs "
                "WHERE sweep_id = ? AND state = 'LEASED'", sweep_id):
        held.setdefault(worker, []).append((job, token))
    return held


def job_rows(db, ids):
    marks = ",".join("?" * len(ids))
    return harness.query(db, f"SELECT id, state, attempts, lease_token, worker_id, last_error, "
                             f"updated_at FROM jobs WHERE id IN ({marks}) ORDER BY id", *ids)


def scenario(cluster, work, tl, script):
    server, port = harness.start_server(work, "127.0.0.1:0", prefix=DEATHSIG,
                                        extra=["--lease-ttl", str(LEASE_TTL)])
    try:
        address = f"127.0.0.1:{port}"
        tl(f"coordinator on {address}, lease TTL {LEASE_TTL:g} s")
        env = {"CLPSWEEP_COORDINATOR": address,
               "CLPSWEEP_WORKER_TOKEN_FILE": work.worker_token,
               # Long enough to finish a batch, longer than KillWait.
               "CLPSWEEP_WORKER_GRACE": str(GRACE)}
        unset = ["CLPSWEEP_WORKER_BIN"]
        if os.path.basename(harness.WORKER) == "clpsweep-worker":
            env["CLPSWEEP_BIN_DIR"] = os.path.dirname(harness.WORKER)
        else:
            env["CLPSWEEP_WORKER_BIN"] = harness.WORKER
            unset = []

        def submit_workers(array):
            return cluster.sbatch(f"--array={array}", "--oversubscribe", "--cpus-per-task=1",
                                  "--time=10", f"--chdir={work.path}",
                                  f"--output={work.file('slurm-%A_%a.out')}", script,
                                  env=env, unset=unset)

        def sweep_done(sweep_id):
            s = harness.status(work, address, sweep_id)
            check(s["state"] not in ("FAILED", "CANCELLED"), f"sweep {sweep_id}: {s}")
            return s if s["state"] == "DONE" else None

        def running(jobs, n):
            return len(jobs) == n and all(j["JobState"] == "RUNNING" for j in jobs)

        # 1. An array of two workers runs a sweep.
        sweep1 = harness.submit(work, address, SWEEP_1)["sweep_id"]
        t = time.monotonic()
        array1 = submit_workers("1-2")
        tl(f"sweep {sweep1} submitted; workers submitted as Slurm array {array1}")
        tasks = cluster.wait_jobs(array1, lambda jobs: running(jobs, 2), timeout=30)
        tl(f"array {array1} running: {cluster.describe(tasks)}")
        harness.wait_until(f"sweep {sweep1} DONE", lambda: sweep_done(sweep1), timeout=150,
                           period=0.5)
        t1 = time.monotonic() - t
        tl(f"sweep {sweep1} DONE {t1:.1f} s after submitting the workers")
        points = harness.check_every_point_once(work.db, sweep1)
        # Both array tasks ran jobs, each under the id the script gives it.
        workers = sorted(w for (w,) in harness.query(
            work.db, "SELECT DISTINCT worker_id FROM jobs WHERE sweep_id = ?", sweep1))
        expected = sorted(f"slurm-{j['JobId']}-{j['ArrayTaskId']}-{socket.gethostname()}"
                          for j in tasks)
        check(workers == expected, f"workers of sweep {sweep1}: {workers}, "
                                   f"expected the array's tasks {expected}")
        tl(f"check: {points} points stored once, by workers {sorted(workers)}")

        # 2. Both workers lease jobs of a second sweep; then one is stopped by
        #    SIGTERM to its batch shell and the other is cancelled.
        sweep2 = harness.submit(work, address, SWEEP_2)["sweep_id"]
        tl(f"sweep {sweep2} submitted")
        def both_leased():
            held = leases(work.db, sweep2)
            return held if len(held) == 2 else None

        held = harness.wait_until("both workers to hold leases", both_leased, timeout=30,
                                  period=0.1)
        by_task = {}
        for worker, jobs in held.items():
            m = WORKER_ID.match(worker)
            check(m is not None, f"worker id {worker!r} is not slurm-JOBID-TASK-HOST")
            by_task[m.group(2)] = (m.group(1), worker, sorted(jobs))
        _, soft_worker, soft_leases = by_task["1"]
        _, hard_worker, hard_leases = by_task["2"]
        tl(f"leases: {soft_worker} {soft_leases}, {hard_worker} {hard_leases}")

        # An array task is ARRAY_TASK; the bare array id would name every task.
        cluster.run("scancel", "--batch", "--signal=TERM", f"{array1}_1")
        tl(f"Slurm job {array1}_1: SIGTERM to the batch shell alone")
        cluster.run("scancel", f"{array1}_2")
        t_cancel = time.monotonic()
        t_cancel_wall = time.time()
        tl(f"Slurm job {array1}_2: scancel")

        array2 = submit_workers("3-4")
        tl(f"replacement workers submitted as Slurm array {array2}")

        ended = cluster.wait_jobs(
            array1, lambda jobs: len(jobs) == 2 and all(
                j["JobState"] in ("COMPLETED", "CANCELLED", "FAILED") for j in jobs),
            timeout=GRACE + 30)
        tl(f"array {array1} ended: {cluster.describe(ended)}")
        state = {j["ArrayTaskId"]: (j["JobState"], j["ExitCode"]) for j in ended}
        check(state["1"] == ("COMPLETED", "0:0"),
              f"task 1, sent SIGTERM, ended {state['1']} (expected COMPLETED 0:0: "
              "the worker finishes the jobs in hand and exits 0)")
        check(state["2"][0] == "CANCELLED", f"task 2 ended {state['2']}")

        harness.wait_until(f"sweep {sweep2} DONE", lambda: sweep_done(sweep2), timeout=150,
                           period=0.5)
        t2 = time.monotonic() - t_cancel
        tl(f"sweep {sweep2} DONE {t2:.1f} s after the cancel")
        points2 = harness.check_every_point_once(work.db, sweep2)

        # Task 1 got one SIGTERM, passed on by the script, and drained: its
        # jobs are DONE under its own leases.
        soft_log = open(work.file(f"slurm-{array1}_1.out"), errors="replace").read()
        check("asking the workers to stop" in soft_log and "no more leases" in soft_log
              and "second signal" not in soft_log and "handing back" not in soft_log,
              f"task 1 did not drain on one SIGTERM:\n{soft_log[-3000:]}")
        old = dict(soft_leases + hard_leases)
        rows = {r[0]: r for r in job_rows(work.db, sorted(old))}
        for job, _ in soft_leases:
            _, st, attempts, token, worker, error, _ = rows[job]
            check((st, attempts, token, worker) == ("DONE", 1, old[job], soft_worker),
                  f"job {job} of the drained worker: {rows[job]}")
        # Task 2 was killed holding its jobs: their leases expired and other
        # workers leased them again under newer fencing tokens. The worker
        # uploads each job as soon as it is done, so one may have finished in
        # the moment between reading the leases and the cancel: that one is
        # DONE under task 2's own lease, stored before the cancel took effect.
        # scancel returns before slurmd has killed the step, seconds later on
        # a loaded machine: 10 s of slack.
        redone_jobs, finished_first = [], []
        for job, _ in hard_leases:
            _, st, attempts, token, worker, error, updated_at = rows[job]
            if (st, attempts, token, worker) == ("DONE", 1, old[job], hard_worker):
                check(updated_at <= t_cancel_wall + 10,
                      f"job {job} was completed by the cancelled worker "
                      f"{updated_at - t_cancel_wall:.1f} s after its cancel: {rows[job]}")
                finished_first.append(job)
                continue
            check(st == "DONE" and attempts >= 2 and token > old[job]
                  and worker not in (soft_worker, hard_worker),
                  f"job {job} of the cancelled worker was not leased again: {rows[job]}")
            redone_jobs.append(job)
        check(redone_jobs, f"every job of the cancelled worker finished before the cancel "
                           f"({finished_first}): no lease expired")
        expired = harness.query(work.db, "SELECT value FROM counters "
                                         "WHERE name = 'leases_expired'")[0][0]
        check(expired >= len(redone_jobs), f"leases_expired = {expired}")
        redone = sorted({rows[j][4] for j in redone_jobs})
        tl(f"check: {points2} points stored once; task 1 drained its {len(soft_leases)} jobs; "
           f"{len(redone_jobs)} jobs of task 2 expired and were run again by {redone}"
           + (f" ({len(finished_first)} finished just before the cancel)" if finished_first
              else ""))
        return t1, t2
    finally:
        server.stop()


def main():
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGHUP, on_signal)
    if os.geteuid() != 0:
        harness.skip("needs root to run slurmctld and slurmd")
    source = os.environ.get("CLPSWEEP_SOURCE_DIR") or os.path.dirname(
        os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    script = os.path.join(source, "deploy", "slurm", "clpsweep-worker.sbatch")
    if not os.path.isfile(script):
        raise SystemExit(f"no batch script at {script} (set CLPSWEEP_SOURCE_DIR)")
    tl = Timeline()
    work = harness.Workdir("clpsweep-slurm-test-")
    try:
        with SlurmCluster(kill_wait=KILL_WAIT) as cluster:
            tl(f"Slurm cluster up in {cluster.started_in:.1f} s")
            try:
                t1, t2 = scenario(cluster, work, tl, script)
            except Exception as e:  # the logs go with the cluster: show them first
                traceback.print_exc()
                dump(work, cluster)
                print(f"FAILED: {e}", flush=True)
                return 1
    except SlurmUnavailable as e:
        shutil.rmtree(work.path, ignore_errors=True)
        harness.skip(str(e))
    finally:
        shutil.rmtree(work.path, ignore_errors=True)
    total = time.monotonic() - tl.start
    print(f"PASSED in {total:.1f} s (array sweep {t1:.1f} s, "
          f"sweep after the cancel {t2:.1f} s)", flush=True)
    return 0


def dump(work, cluster):
    """The tails of every log, written before the directories go."""
    for name in sorted(os.listdir(work.path)):
        if name.endswith((".log", ".out")):
            text = open(work.file(name), errors="replace").read().splitlines()
            print(f"--- {name} (last 30 lines) ---", *text[-30:], sep="\n")
    if cluster is not None and cluster.dir:
        print(cluster.logs())


if __name__ == "__main__":
    sys.exit(main())
