#!/usr/bin/env python3
"""The container image of deploy/docker/Dockerfile, built and run for real.

With podman (no Docker daemon is needed; runc as its runtime, cgroupfs as its
cgroup manager), as root:
  1. a Debian 12 base image is made with debootstrap from Debian's mirror and
     imported as debian:12 and debian:12-slim (or reused when one is there);
  2. the image is built from the clean tree: the files git tracks, as they
     are in the working tree, nothing else;
  3. a coordinator container runs on a named volume (the image's
     /var/lib/clpsweep), with two worker containers; a client on the host
     submits a sweep;
  4. one worker container is killed (SIGKILL) in the middle of a job, then
     the coordinator container is killed and started again on its volume;
  5. the sweep finishes on the other worker, and every point of it is
     stored exactly once, read from the volume.
Prints the time each step took. Exits 77 (skipped), saying why, without
root, podman, runc or debootstrap (scripts/setup-debian.sh installs them),
when debootstrap cannot reach a Debian mirror, or when podman cannot run a
container on this machine at all.
The containers, the volume and the test's image are removed at the end; the
base image and the build's cached layers are kept for the next run
(`podman image prune` frees the layers). CLPSWEEP_DEBIAN_MIRROR overrides
the mirror (default: the host's first Debian mirror, else deb.debian.org).
"""

import os
import re
import shutil
import socket
import subprocess
import sys
import time
import traceback

import harness

SRC = os.environ.get("CLPSWEEP_SOURCE_DIR") or os.path.dirname(os.path.dirname(
    os.path.dirname(os.path.abspath(__file__))))
BASE = "docker.io/library/debian:12"
BASE_SLIM = "docker.io/library/debian:12-slim"
SWEEP = {"name": "container", "robots": [3], "resolver": "CLP",
         "r": {"start": 0.5, "stop": 2.0, "count": 10}, "rho": [0.1, 0.2, 0.3, 0.4],
         "cycles": 600, "points_per_job": 2}
LEASE_TTL = 3


class SkipTest(Exception):
    pass


class Podman:
    """podman with this machine's two workarounds: runc rather than crun,
    which refuses a hybrid cgroup layout, cgroupfs rather than systemd, and a
    containers.conf without default ulimits, which podman would raise above
    the hard limit."""

    def __init__(self, work):
        self.conf = work.write("containers.conf", "[containers]\ndefault_ulimits = []\n")
        self.env = dict(os.environ, CONTAINERS_CONF=self.conf)

    def exists(self, image):
        return subprocess.run(["podman", "image", "exists", image], env=self.env).returncode == 0

    def __call__(self, *args, check=True, timeout=120, log=None):
        argv = ["podman", "--runtime", "runc", "--cgroup-manager", "cgroupfs", *args]
        out = open(log, "ab") if log else subprocess.PIPE
        try:
            done = subprocess.run(argv, stdout=out, stderr=subprocess.STDOUT if log else
                                  subprocess.PIPE, env=self.env, timeout=timeout)
        finally:
            if log:
                out.close()
        if check and done.returncode != 0:
            detail = open(log, errors="replace").read()[-3000:] if log else (
                done.stderr.decode(errors="replace"))
            raise AssertionError(f"{' '.join(argv)} failed ({done.returncode}):\n{detail}")
        return done.stdout.decode(errors="replace").strip() if not log else ""


def check(condition, message):
    if not condition:
        raise AssertionError(message)


def debian_mirror():
    """The mirror debootstrap fetches from: $CLPSWEEP_DEBIAN_MIRROR, else
    the host's first Debian mirror, else deb.debian.org."""
    if os.environ.get("CLPSWEEP_DEBIAN_MIRROR"):
        return os.environ["CLPSWEEP_DEBIAN_MIRROR"]
    paths = ["/etc/apt/sources.list"]
    if os.path.isdir("/etc/apt/sources.list.d"):
        paths += [os.path.join("/etc/apt/sources.list.d", n)
                  for n in sorted(os.listdir("/etc/apt/sources.list.d"))
                  if n.endswith((".list", ".sources"))]
    for path in paths:
        if not os.path.exists(path):
            continue
        text = open(path, errors="replace").read()
        for m in re.finditer(r"^(?:URIs:|deb)\s+(?:\[[^\]]*\]\s+)?(https?://\S+)\s", text,
                             re.M):
            if "security" not in m.group(1):
                return m.group(1).rstrip("/")
    return "http://deb.debian.org/debian"


def clean_tree(dest):
    """The files git tracks, as they are in the working tree (the whole tree
    when it is not a git checkout)."""
    listed = subprocess.run(["git", "-C", SRC, "ls-files", "-z"], capture_output=True)
    if listed.returncode != 0:
        shutil.copytree(SRC, dest, dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns("build*", "out", ".git", "*.db*"))
        return "the source folder (not a git checkout)"
    files = [f for f in listed.stdout.decode().split("\0") if f]
    for f in files:
        path = os.path.join(SRC, f)
        if os.path.isfile(path) or os.path.islink(path):
            os.makedirs(os.path.dirname(os.path.join(dest, f)), exist_ok=True)
            shutil.copy2(path, os.path.join(dest, f), follow_symlinks=False)
    return f"{len(files)} tracked files"


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main():
    if os.geteuid() != 0:
        harness.skip("building and running the image with podman needs root here")
    for tool in ("podman", "runc", "debootstrap"):
        if shutil.which(tool) is None:
            harness.skip(f"no {tool} (scripts/setup-debian.sh installs podman, runc and"
                         " debootstrap)")
    work = harness.Workdir("clpsweep-container-")
    podman = Podman(work)
    tag = f"localhost/clpsweep:test-{os.getpid()}"
    names = {role: f"clpsweep-test-{os.getpid()}-{role}" for role in ("coord", "w1", "w2")}
    volume = f"clpsweep-test-{os.getpid()}"
    times = {}
    outcome = 1
    skipped = None
    t_all = time.time()
    try:
        # 1. The base image.
        t = time.time()
        if podman.exists(BASE):
            harness.log(f"base image {BASE} is there: reused")
        else:
            mirror = debian_mirror()
            rootfs = work.file("rootfs")
            harness.log(f"making the base image with debootstrap from {mirror}")
            done = subprocess.run(["debootstrap", "--variant=minbase", "bookworm", rootfs, mirror],
                                  capture_output=True, text=True, timeout=900)
            if done.returncode != 0:
                skip = f"debootstrap cannot make a base image from {mirror}: " + (
                    done.stderr.strip().splitlines() or ["?"])[-1]
                raise SkipTest(skip)
            tar = subprocess.Popen(["tar", "-C", rootfs, "-c", "."], stdout=subprocess.PIPE)
            imported = subprocess.run(
                ["podman", "--runtime", "runc", "--cgroup-manager", "cgroupfs", "import", "-",
                 BASE], stdin=tar.stdout, capture_output=True, env=podman.env, timeout=600)
            tar.wait()
            check(imported.returncode == 0, f"podman import failed: {imported.stderr}")
            shutil.rmtree(rootfs, ignore_errors=True)
        if not podman.exists(BASE_SLIM):
            podman("tag", BASE, BASE_SLIM)
        times["base image"] = time.time() - t
        # Whether podman can run a container here at all (its storage and
        # runtime): if not, the machine cannot run this test.
        probe = subprocess.run(["podman", "--runtime", "runc", "--cgroup-manager", "cgroupfs",
                                "run", "--rm", "--network", "host", BASE, "true"],
                               capture_output=True, text=True, env=podman.env, timeout=300)
        if probe.returncode != 0:
            raise SkipTest("podman cannot run a container here: " +
                           (probe.stderr.strip().splitlines() or ["?"])[-1])

        # 2. The image, from the clean tree.
        t = time.time()
        context = work.file("context")
        what = clean_tree(context)
        harness.log(f"building {tag} from {what}")
        podman("build", "--network", "host", "-f",
               os.path.join(context, "deploy", "docker", "Dockerfile"), "-t", tag, context,
               timeout=1800, log=work.file("build.log"))
        times["image build"] = time.time() - t
        size = podman("image", "inspect", tag, "--format", "{{.Size}}")
        harness.log(f"image built in {times['image build']:.0f} s, {int(size) >> 20} MiB")
        shutil.rmtree(context, ignore_errors=True)
        version = podman("run", "--rm", tag, "clpsweep", "--version")
        host_version = subprocess.run([harness.CLIENT, "--version"], capture_output=True,
                                      text=True).stdout.strip()
        check(version == host_version,
              f"the image's clpsweep is {version!r}, the tree's {host_version!r}")

        # 3. A coordinator on a volume, two workers, a sweep.
        t = time.time()
        secrets = work.file("secrets")
        os.mkdir(secrets)
        for name in ("client.token", "worker.token"):
            shutil.copy(work.file(name), os.path.join(secrets, name))
            os.chmod(os.path.join(secrets, name), 0o644)  # the image's uid 10001 reads them
        os.chmod(secrets, 0o755)
        podman("volume", "create", volume)
        port = free_port()
        address = f"127.0.0.1:{port}"
        mount = ["-v", f"{secrets}:/run/secrets:ro"]

        def start_coordinator():
            podman("start", names["coord"])

        podman("run", "-d", "--name", names["coord"], "--network", "host",
               "-v", f"{volume}:/var/lib/clpsweep", *mount, tag, "clpsweep-server",
               "--listen", address, "--db", "/var/lib/clpsweep/clpsweep.db",
               "--client-token-file", "/run/secrets/client.token",
               "--worker-token-file", "/run/secrets/worker.token", "--lease-ttl", str(LEASE_TTL))

        def listening(times_seen):
            # clpsweep-server prints "listening PORT" on stdout once it serves.
            out = podman("logs", names["coord"], check=False) or ""
            return out.count(f"listening {port}") >= times_seen

        harness.wait_until("the coordinator container to listen", lambda: listening(1), 60)
        for w in ("w1", "w2"):
            podman("run", "-d", "--name", names[w], "--network", "host", *mount, tag,
                   "clpsweep-worker", "--coordinator", address,
                   "--token-file", "/run/secrets/worker.token", "--threads", "1",
                   "--jobs-per-thread", "1", "--worker-id", w)
        db = os.path.join(podman("volume", "inspect", volume, "--format", "{{.Mountpoint}}"),
                          "clpsweep.db")
        submitted = harness.submit(work, address, SWEEP)
        sweep_id = submitted["sweep_id"]
        harness.log(f"sweep {sweep_id}: {submitted['points_total']} points; coordinator and two"
                    f" workers in containers, the database on volume {volume}")

        # 4. Kill worker 1 in the middle of a job, then the coordinator.
        def w1_running():
            rows = harness.query(db, "SELECT id FROM jobs WHERE state = 'LEASED' AND"
                                     " worker_id = 'w1' AND lease_expires_at > ?", time.time())
            done = harness.query(db, "SELECT count(*) FROM jobs WHERE state = 'DONE'")[0][0]
            return rows if rows and done >= 2 else None

        leased = harness.wait_until("worker w1 to run a job after two are done", w1_running, 120,
                                    period=0.1)
        podman("kill", "--signal", "KILL", names["w1"])
        harness.log(f"worker container w1 killed (SIGKILL) while it ran job {leased[0][0]}")
        podman("kill", "--signal", "KILL", names["coord"])
        harness.log("coordinator container killed (SIGKILL)")
        start_coordinator()
        harness.wait_until("the coordinator container to listen again", lambda: listening(2), 60)
        harness.log("coordinator container started again on its volume")

        # 5. The sweep ends on w2; every point once.
        final = harness.wait_until(
            "the sweep to finish",
            lambda: (lambda s: s if s["state"] in ("DONE", "FAILED", "CANCELLED") else None)(
                harness.status(work, address, sweep_id)), 300, period=0.5)
        check(final["state"] == "DONE" and final["points_failed"] == 0,
              f"the sweep ended {final['state']} with {final['points_failed']} failed points")
        job = harness.query(db, "SELECT state, attempts, worker_id FROM jobs WHERE id = ?",
                            leased[0][0])[0]
        check(job[0] == "DONE" and job[2] == "w2",
              f"job {leased[0][0]}, w1's when it was killed, ended {job}")
        podman("stop", "-t", "10", names["coord"])
        points = harness.check_every_point_once(db, sweep_id)
        times["run"] = time.time() - t
        harness.log(f"sweep {sweep_id} DONE; each of its {points} points stored once;"
                    f" w1's job {leased[0][0]} finished by w2 (attempt {job[1]})")
        outcome = 0
    except SkipTest as e:
        skipped = str(e)
    except AssertionError as e:
        print(f"FAILED: {e}", flush=True)
    except Exception:
        traceback.print_exc()
    finally:
        for name in names.values():
            podman("rm", "-f", "-t", "2", name, check=False)
        podman("volume", "rm", "-f", volume, check=False)
        podman("rmi", "-f", tag, check=False)
    if skipped:
        shutil.rmtree(work.path, ignore_errors=True)
        harness.skip(skipped)
    times["total"] = time.time() - t_all
    print("container test times: " + ", ".join(f"{k} {v:.0f} s" for k, v in times.items()),
          flush=True)
    if outcome == 0:
        print("PASSED", flush=True)
        shutil.rmtree(work.path, ignore_errors=True)
    else:
        print(f"logs in {work.path}", flush=True)
    return outcome


if __name__ == "__main__":
    sys.exit(main())
