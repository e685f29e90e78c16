"""A real single-node Slurm cluster made of plain processes, for tests.

    with SlurmCluster() as cluster:
        job = cluster.sbatch("--array=1-2", "script.sbatch")
        cluster.wait_jobs(job, lambda states: ...)

munged, slurmctld and slurmd run in the foreground as children of the test,
with every file they use (key, sockets, state, spool, logs, slurm.conf) in one
temporary directory, on ports of their own: nothing in /etc is read or
written, and a Slurm or munge already installed as a service is left alone.
Leaving the `with` block, even by an exception, cancels every job, stops the
daemons, kills whatever they left behind and removes the directory.

The cluster needs root (slurmd starts jobs as their user) and the Debian
packages slurmctld, slurmd, slurm-client and munge. Without them, or when the
daemons do not come up, starting raises SlurmUnavailable with the reason; the
tests turn that into a skip. Run as a script, this file brings a cluster up,
runs one `srun` and tears it down (exit 0, or 77 with the reason).
"""

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

NODE = "clpsweep-node"
PARTITION = "debug"
DAEMONS = ("munged", "mungekey", "slurmctld", "slurmd")
CLIENTS = ("sbatch", "srun", "squeue", "scancel", "scontrol", "sinfo")
# The daemons die with the test, even when it is killed with SIGKILL.
DEATHSIG = ["setpriv", "--pdeathsig", "KILL", "--"] if shutil.which("setpriv") else []


class SlurmUnavailable(Exception):
    """Slurm cannot run here; the message says why."""


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tail(path, lines=15):
    try:
        with open(path, "rb") as f:
            text = f.read().decode(errors="replace")
    except OSError:
        return "(no log)"
    return "\n".join(text.splitlines()[-lines:])


def _alive(pid):
    """True while `pid` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            stat = f.read()
    except OSError:
        return False
    # The state follows the command name, which is in parentheses.
    return stat[stat.rfind(")") + 2:][:1] not in ("Z", "X", "")


def _pids_with_env(entry):
    """Processes whose environment holds `entry` (bytes, NAME=value)."""
    found = []
    for name in os.listdir("/proc"):
        if not name.isdigit() or int(name) == os.getpid():
            continue
        try:
            with open(f"/proc/{name}/environ", "rb") as f:
                env = f.read().split(b"\0")
        except OSError:
            continue
        if entry in env:
            found.append(int(name))
    return found


class SlurmCluster:
    """One slurmctld and one slurmd on 127.0.0.1, authenticated by a private
    munged. `env` is the environment clients need (SLURM_CONF); jobs inherit
    it from sbatch."""

    def __init__(self, kill_wait=2, prefix="clpsweep-slurm-"):
        self.kill_wait = kill_wait
        self.prefix = prefix
        self.dir = None
        self.procs = {}
        self.env = dict(os.environ)

    # -- life cycle --------------------------------------------------------

    def __enter__(self):
        try:
            self.start()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc):
        self.stop()
        return False

    def start(self):
        if os.geteuid() != 0:
            raise SlurmUnavailable("a Slurm cluster of plain processes needs root "
                                   "(slurmd runs jobs as their user)")
        missing = [t for t in DAEMONS + CLIENTS if not shutil.which(t, path=self._path())]
        if missing:
            raise SlurmUnavailable(
                f"not installed: {', '.join(missing)} (Debian: apt-get install "
                "slurmctld slurmd slurm-client munge; scripts/setup-debian.sh does it)")
        t0 = time.time()
        self.dir = tempfile.mkdtemp(prefix=self.prefix)
        os.chmod(self.dir, 0o755)  # munged refuses group- or world-writable dirs
        for sub in ("munge", "state", "spool", "log"):
            os.mkdir(self.path(sub), 0o755)
        self.conf = self.path("slurm.conf")
        self.env["SLURM_CONF"] = self.conf
        self.env["PATH"] = self._path()
        self._start_munge()
        self._write_conf()
        self._spawn("slurmctld", ["slurmctld", "-D", "-f", self.conf])
        self._spawn("slurmd", ["slurmd", "-D", "-N", NODE, "-f", self.conf])
        self._wait_idle(timeout=30)
        self.started_in = time.time() - t0

    def stop(self):
        """Cancels every job, stops the daemons, kills what is left of the
        jobs and removes the directory. Safe to call more than once."""
        if self.dir is None:
            return
        try:
            if self._up("slurmctld"):
                self._cancel_everything()
        finally:
            for name in ("slurmd", "slurmctld", "munged"):
                self._terminate(name)
            # Job processes outlive slurmd and slurmstepd; each carries our
            # SLURM_CONF, which names a directory no other cluster uses.
            leftovers = _pids_with_env(f"SLURM_CONF={self.conf}".encode())
            for pid in leftovers:
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
            deadline = time.time() + 10
            while any(_alive(p) for p in leftovers) and time.time() < deadline:
                time.sleep(0.05)
            shutil.rmtree(self.dir, ignore_errors=True)
            self.dir = None

    # -- clients -----------------------------------------------------------

    def path(self, *parts):
        return os.path.join(self.dir, *parts)

    def run(self, *argv, check=True, timeout=30, env=None):
        """Runs a Slurm client command against this cluster."""
        full_env = dict(self.env)
        if env:
            full_env.update(env)
        done = subprocess.run(list(argv), capture_output=True, text=True, timeout=timeout,
                              env=full_env)
        if check and done.returncode != 0:
            raise RuntimeError(f"{' '.join(argv)} failed ({done.returncode}):\n"
                               f"{done.stdout}{done.stderr}")
        return done

    def sbatch(self, *args, env=None, unset=()):
        """Submits a batch job; returns its job id (the array's id for an
        array). `env` adds to, `unset` removes from the job's environment."""
        full_env = dict(self.env)
        full_env.update(env or {})
        for name in unset:
            full_env.pop(name, None)
        done = subprocess.run(["sbatch", "--parsable", *args], capture_output=True,
                              text=True, timeout=30, env=full_env)
        if done.returncode != 0:
            raise RuntimeError(f"sbatch {' '.join(args)} failed ({done.returncode}):\n"
                               f"{done.stdout}{done.stderr}")
        return done.stdout.strip().split(";")[0]

    def jobs(self, job_id):
        """Every job (each array task) of `job_id`, as a list of dicts of
        `scontrol -o show job` fields (JobId, ArrayTaskId, JobState,
        ExitCode, ...). Works without slurmdbd, for MinJobAge after the end."""
        done = self.run("scontrol", "-o", "show", "job", str(job_id), check=False)
        if done.returncode != 0:
            return []
        jobs = []
        for line in done.stdout.splitlines():
            fields = dict(re.findall(r"(\w+)=(\S*)", line))
            if "JobId" in fields:
                jobs.append(fields)
        return jobs

    def wait_jobs(self, job_id, predicate, timeout, period=0.5):
        """Polls jobs(job_id) until predicate(jobs) is true; returns the jobs."""
        deadline = time.time() + timeout
        while True:
            jobs = self.jobs(job_id)
            if predicate(jobs):
                return jobs
            if time.time() >= deadline:
                raise AssertionError(f"Slurm job {job_id} did not reach the expected state "
                                     f"in {timeout} s: {self.describe(jobs)}")
            time.sleep(period)

    @staticmethod
    def describe(jobs):
        return ", ".join(f"{j.get('JobId')}(task {j.get('ArrayTaskId', '-')}) "
                         f"{j.get('JobState')} {j.get('ExitCode')}" for j in jobs) or "no jobs"

    def logs(self):
        """The tails of the daemons' logs, for a failure message."""
        return "\n".join(f"--- {name} ---\n{_tail(self.path('log', name + '.log'))}"
                         for name in ("munged", "slurmctld", "slurmd"))

    # -- internals ---------------------------------------------------------

    @staticmethod
    def _path():
        # The daemons live in /usr/sbin, which a non-login PATH may lack.
        parts = os.environ.get("PATH", "").split(os.pathsep)
        for extra in ("/usr/sbin", "/sbin", "/usr/bin", "/bin"):
            if extra not in parts:
                parts.append(extra)
        return os.pathsep.join(p for p in parts if p)

    def _spawn(self, name, argv):
        log = open(self.path("log", name + ".log"), "ab")
        self.procs[name] = subprocess.Popen(DEATHSIG + argv, stdout=log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, env=self.env,
                                            start_new_session=True)
        log.close()

    def _up(self, name):
        p = self.procs.get(name)
        return p is not None and p.poll() is None

    def _start_munge(self):
        key = self.path("munge", "munge.key")
        self.munge_socket = self.path("munge", "munge.socket.2")
        done = subprocess.run(["mungekey", "--create", f"--keyfile={key}"],
                              capture_output=True, text=True, env=self.env)
        if done.returncode != 0:
            raise SlurmUnavailable(f"mungekey --create failed: {done.stderr.strip()}")
        os.chmod(key, 0o400)
        self._spawn("munged", ["munged", "-F", f"--socket={self.munge_socket}",
                               f"--key-file={key}",
                               f"--pid-file={self.path('munge', 'munged.pid')}",
                               f"--seed-file={self.path('munge', 'munged.seed')}"])
        deadline = time.time() + 10
        while not os.path.exists(self.munge_socket):
            if not self._up("munged") or time.time() > deadline:
                raise SlurmUnavailable("munged did not start:\n" +
                                       _tail(self.path("log", "munged.log")))
            time.sleep(0.05)

    def _hardware(self):
        """The node's line from `slurmd -C`, less its name."""
        done = subprocess.run(["slurmd", "-C"], capture_output=True, text=True,
                              env=self.env, timeout=30)
        first = done.stdout.splitlines()[0] if done.stdout else ""
        if done.returncode != 0 or not first.startswith("NodeName="):
            raise SlurmUnavailable(f"slurmd -C failed: {done.stderr.strip() or done.stdout}")
        return " ".join(f for f in first.split() if not f.startswith("NodeName="))

    def _write_conf(self):
        d = self.path
        lines = [
            "ClusterName=clpsweep-test",
            "SlurmctldHost=localhost",
            f"SlurmctldPort={_free_port()}",
            f"SlurmdPort={_free_port()}",
            "SlurmUser=root",
            "SlurmdUser=root",
            "AuthType=auth/munge",
            "CredType=cred/munge",
            f"AuthInfo=socket={self.munge_socket}",
            f"StateSaveLocation={d('state')}",
            f"SlurmdSpoolDir={d('spool')}",
            f"SlurmctldPidFile={d('slurmctld.pid')}",
            f"SlurmdPidFile={d('slurmd.pid')}",
            # Without cgroups: track processes by parentage and bind nothing.
            # With the defaults jobs "complete" without running and the node drains.
            "ProctrackType=proctrack/linuxproc",
            "TaskPlugin=task/none",
            # Allocate single CPUs, so that array tasks run side by side.
            "SelectType=select/cons_tres",
            "SelectTypeParameters=CR_CPU",
            "SchedulerType=sched/backfill",
            "MpiDefault=none",
            "JobAcctGatherType=jobacct_gather/none",
            "AccountingStorageType=accounting_storage/none",
            "JobCompType=jobcomp/none",
            f"KillWait={self.kill_wait}",
            "ReturnToService=2",
            "EnforcePartLimits=ALL",
            "MailProg=/bin/true",
            f"NodeName={NODE} NodeAddr=127.0.0.1 {self._hardware()} State=UNKNOWN",
            f"PartitionName={PARTITION} Nodes={NODE} Default=YES MaxTime=INFINITE State=UP",
        ]
        with open(self.conf, "w") as f:
            f.write("\n".join(lines) + "\n")

    def _wait_idle(self, timeout):
        deadline = time.time() + timeout
        state = ""
        while time.time() < deadline:
            for name in ("slurmctld", "slurmd"):
                if not self._up(name):
                    raise SlurmUnavailable(f"{name} exited at start:\n{self.logs()}")
            done = self.run("sinfo", "-h", "-N", "-n", NODE, "-o", "%T", check=False,
                            timeout=10)
            state = done.stdout.strip()
            if done.returncode == 0 and state == "idle":
                return
            time.sleep(0.2)
        raise SlurmUnavailable(f"node {NODE} not idle after {timeout} s "
                               f"(state {state!r}):\n{self.logs()}")

    def _cancel_everything(self):
        done = self.run("squeue", "-h", "-o", "%A", check=False, timeout=10)
        ids = sorted(set(done.stdout.split())) if done.returncode == 0 else []
        if not ids:
            return
        self.run("scancel", *ids, check=False, timeout=10)
        # Cancelled jobs leave squeue once their processes are gone: SIGTERM,
        # then SIGKILL after KillWait.
        deadline = time.time() + self.kill_wait + 15
        while time.time() < deadline:
            done = self.run("squeue", "-h", "-o", "%A", check=False, timeout=10)
            if done.returncode != 0 or not done.stdout.strip():
                return
            time.sleep(0.2)

    def _terminate(self, name):
        p = self.procs.pop(name, None)
        if p is None:
            return
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except OSError:
                pass
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except OSError:
                    pass
                p.wait()


def main():
    try:
        with SlurmCluster() as cluster:
            print(f"cluster up in {cluster.started_in:.2f} s ({cluster.dir})", flush=True)
            done = cluster.run("srun", "-n1", "hostname")
            print(f"srun -n1 hostname: {done.stdout.strip()}", flush=True)
    except SlurmUnavailable as e:
        print(f"SKIPPED: {e}", flush=True)
        return 77
    return 0


if __name__ == "__main__":
    sys.exit(main())
