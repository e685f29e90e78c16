#!/usr/bin/python3
"""Offline checks of the shipped deployment files in deploy/.

Run from the repository root:

    /usr/bin/python3 tests/deploy/manifests_test.py

What it checks, without a cluster, a Docker daemon or a running systemd:

- Kubernetes (deploy/k8s): every YAML document parses and has the fields
  its kind needs; selectors match pod labels; Services, probes and
  commands agree on ports; secret volumes name Secrets and keys that exist;
  the worker's CPU request, CPU limit and --threads are equal; grace
  periods leave the programs time to stop; `kubectl kustomize` builds the
  kustomization (when kubectl is on PATH).
- Docker (deploy/docker): the Dockerfile's stages, user, copied binaries
  and ports; its runtime packages cover every package owning a shared
  library the binaries link (ldd and dpkg -S, now); the build stage has the
  build dependencies of scripts/setup-debian.sh; the compose file's
  structure, and `docker-compose config -q` (when installed).
- systemd (deploy/systemd): credentials, stop timeouts, hardening, and
  `systemd-analyze verify` and `security --offline` on copies of the units.
- Everywhere, commands included in the READMEs: every flag given to
  clpsweep-server, clpsweep-worker or clpsweep exists in that program's
  --help.

The binaries come from $CLPSWEEP_SERVER_BIN, $CLPSWEEP_WORKER_BIN and
$CLPSWEEP_CLIENT_BIN (set by CTest; default build/server/clpsweep-server and
so on); the repository from $CLPSWEEP_SOURCE_DIR (default: two levels above
this script).

A sub-check whose tool (kubectl, docker-compose, systemd-analyze, ldd,
dpkg, apt-cache) is absent is skipped with the reason; the structural
checks always run. Exit status 0: every check passed; 1: at least one
failed (each failure is printed).
"""

import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

try:
    import yaml
except ImportError:  # pragma: no cover - reported, not skipped
    print("FAIL: PyYAML is missing (Debian: apt-get install python3-yaml)", flush=True)
    sys.exit(1)

SRC = Path(os.environ.get("CLPSWEEP_SOURCE_DIR") or Path(__file__).resolve().parents[2])
DEPLOY = SRC / "deploy"
BUILD = SRC / "build"
PROGRAMS = {
    "clpsweep-server": os.environ.get("CLPSWEEP_SERVER_BIN")
    or str(BUILD / "server" / "clpsweep-server"),
    "clpsweep-worker": os.environ.get("CLPSWEEP_WORKER_BIN")
    or str(BUILD / "worker" / "clpsweep-worker"),
    "clpsweep": os.environ.get("CLPSWEEP_CLIENT_BIN") or str(BUILD / "client" / "clpsweep"),
}

# The uid the image runs as, which the manifests must use too.
UID = 10001
# Time a stopping worker needs beyond --grace: its uploads and hand-backs,
# each call bounded by the worker's 30 s RPC deadline.
UPLOAD_ALLOWANCE_S = 30
# Packages of scripts/setup-debian.sh the build stage needs besides its -dev
# packages, and -dev packages only the tests and benchmarks use.
BUILD_TOOLS = {"build-essential", "cmake", "ninja-build", "pkg-config", "protobuf-compiler",
               "protobuf-compiler-grpc"}
TEST_ONLY_DEV = {"libgtest-dev", "libgmock-dev", "libbenchmark-dev", "liborocos-kdl-dev"}
# systemd-analyze security --offline: the highest exposure accepted, x10.
SECURITY_THRESHOLD = 30


# ------------------------------------------------------------------ reporting

class Report:
    def __init__(self):
        self.failures = []
        self.passed = 0
        self.skipped = []
        self.section = ""

    def begin(self, title):
        self.section = title
        print(f"\n== {title}", flush=True)

    def check(self, ok, what, detail=""):
        if ok:
            self.passed += 1
            print(f"  ok    {what}", flush=True)
        else:
            message = f"[{self.section}] {what}" + (f": {detail}" if detail else "")
            self.failures.append(message)
            print(f"  FAIL  {what}" + (f": {detail}" if detail else ""), flush=True)
        return ok

    def fail(self, what, detail=""):
        return self.check(False, what, detail)

    def skip(self, what, reason):
        self.skipped.append(f"[{self.section}] {what}: {reason}")
        print(f"  skip  {what}: {reason}", flush=True)

    def note(self, text):
        print(f"  note  {text}", flush=True)


R = Report()


def rel(path):
    try:
        return str(Path(path).relative_to(SRC))
    except ValueError:
        return str(path)


def run(argv, **kwargs):
    return subprocess.run(argv, capture_output=True, text=True, timeout=60, **kwargs)


# ------------------------------------------------------- the programs' --help

class Program:
    """The options a program (or a client subcommand) accepts, from --help:
    name -> (takes_value, default or None)."""

    OPTION = re.compile(r"^\s*(?:-\w,)?(--[a-z0-9][a-z0-9-]*)(?:( [A-Z]\S*)|(?=\s|$))", re.M)

    def __init__(self, label, text):
        self.label = label
        self.options = {}
        for m in self.OPTION.finditer(text):
            kind = (m.group(2) or "").strip()
            default = None
            if "=" in kind:
                default = kind.rsplit("=", 1)[1]
            self.options[m.group(1)] = (bool(kind), default)
        self.subcommands = set()
        block = re.search(r"^Subcommands:\n((?:  .*\n?)*)", text, re.M)
        if block:
            self.subcommands = {line.split()[0] for line in block.group(1).splitlines()
                                if line.strip()}

    def default(self, flag):
        return self.options.get(flag, (False, None))[1]


_help_cache = {}


def program_help(name, sub=None):
    """The Program for `name [sub] --help`, or None (with a failure) when the
    binary cannot be run."""
    key = (name, sub)
    if key in _help_cache:
        return _help_cache[key]
    path = PROGRAMS[name]
    result = None
    if not os.access(path, os.X_OK):
        R.fail(f"{name} is runnable", f"{path} is not an executable (set CLPSWEEP_"
               f"{'CLIENT' if name == 'clpsweep' else name.split('-')[1].upper()}_BIN)")
    else:
        argv = [path] + ([sub] if sub else []) + ["--help"]
        done = run(argv)
        if done.returncode != 0:
            R.fail(f"`{' '.join([name] + ([sub] if sub else []))} --help` succeeds",
                   (done.stderr or done.stdout).strip()[:300])
        else:
            result = Program(" ".join([name] + ([sub] if sub else [])), done.stdout)
    _help_cache[key] = result
    return result


def parse_command(argv, where):
    """Checks a command line of one of the three programs against its --help.

    Returns (program name, {flag: value}) or None when argv does not start
    with one of them. A value of True marks a flag without a value."""
    if not argv:
        return None
    name = os.path.basename(argv[0])
    if name not in PROGRAMS:
        return None
    args = list(argv[1:])
    sub = None
    if name == "clpsweep":
        top = program_help("clpsweep")
        if not args or args[0].startswith("-"):
            return name, {}
        sub = args.pop(0)
        if top is not None and sub not in top.subcommands:
            R.fail(f"{where}: `clpsweep {sub}` is a subcommand",
                   f"clpsweep --help lists {sorted(top.subcommands)}")
            return name, {}
    spec = program_help(name, sub)
    flags = {}
    bad = []
    i = 0
    while i < len(args):
        token = args[i]
        i += 1
        if not token.startswith("--"):
            continue  # a positional (or the value of a flag, consumed below)
        flag, eq, inline = token.partition("=")
        if spec is None:
            # No --help to go by (reported already): read `--flag value`
            # pairs as such, so that the other checks still run.
            takes_value = eq == "" and i < len(args) and not args[i].startswith("--")
        elif flag in spec.options:
            takes_value = spec.options[flag][0]
        else:
            bad.append(flag)
            continue
        if not takes_value:
            flags[flag] = True
        elif eq:
            flags[flag] = inline
        elif i < len(args) and not args[i].startswith("--"):
            flags[flag] = args[i]
            i += 1
        else:
            R.fail(f"{where}: {flag} has a value", " ".join(argv))
    if spec is not None:
        R.check(not bad, f"{where}: every flag of `{spec.label}` exists in its --help",
                f"unknown: {', '.join(bad)}")
    return name, flags


def port_of(address):
    """7461 from '0.0.0.0:7461', '[::]:7461' or 'host:7461'."""
    m = re.search(r":(\d+)$", str(address))
    return int(m.group(1)) if m else None


def number(value, default=None):
    try:
        return float(value)
    except (TypeError, ValueError):
        return default


# The programs' defaults, for when their --help cannot be read.
KNOWN_DEFAULTS = {("clpsweep-server", "--listen"): "127.0.0.1:7461",
                  ("clpsweep-server", "--shutdown-grace"): "10",
                  ("clpsweep-worker", "--grace"): "20",
                  ("clpsweep-worker", "--threads"): "0"}


def effective(program, flags, flag):
    """The value of `flag`: given, else the --help default."""
    if flag in flags:
        return flags[flag]
    spec = program_help(program)
    return spec.default(flag) if spec else KNOWN_DEFAULTS.get((program, flag))


# ------------------------------------------------------------------ Kubernetes

REQUIRED_FIELDS = {
    "Service": [("spec", "ports")],
    "StatefulSet": [("spec", "selector", "matchLabels"), ("spec", "serviceName"),
                    ("spec", "template", "metadata", "labels"),
                    ("spec", "template", "spec", "containers")],
    "Deployment": [("spec", "selector", "matchLabels"),
                   ("spec", "template", "metadata", "labels"),
                   ("spec", "template", "spec", "containers")],
    "Secret": [],
}


def dig(obj, *keys):
    for k in keys:
        if not isinstance(obj, dict) or k not in obj:
            return None
        obj = obj[k]
    return obj


def cpu_cores(quantity):
    """'4' -> 4.0, '500m' -> 0.5, 2 -> 2.0; None when malformed."""
    text = str(quantity)
    m = re.fullmatch(r"(\d+(?:\.\d+)?)(m?)", text)
    if not m:
        return None
    value = float(m.group(1))
    return value / 1000 if m.group(2) else value


def load_yaml_documents(path):
    try:
        with open(path) as f:
            return [d for d in yaml.safe_load_all(f) if d is not None]
    except yaml.YAMLError as e:
        R.fail(f"{rel(path)} parses as YAML", str(e).replace("\n", " "))
        return []


def check_kubernetes():
    R.begin("Kubernetes: deploy/k8s")
    k8s = DEPLOY / "k8s"
    files = sorted(k8s.glob("*.yaml")) + sorted(k8s.glob("*.yml"))
    if not R.check(bool(files), "deploy/k8s holds YAML files"):
        return
    objects = []  # (file, doc)
    kustomization = None
    for path in files:
        docs = load_yaml_documents(path)
        R.check(bool(docs), f"{rel(path)} parses ({len(docs)} document(s))")
        for doc in docs:
            if not isinstance(doc, dict):
                R.fail(f"{rel(path)}: a document is a mapping")
                continue
            if doc.get("kind") == "Kustomization":
                kustomization = (path, doc)
                continue
            objects.append((path, doc))

    by_kind = {}
    for path, doc in objects:
        kind, name = doc.get("kind"), dig(doc, "metadata", "name")
        ok = bool(doc.get("apiVersion")) and bool(kind) and bool(name)
        R.check(ok, f"{rel(path)}: {kind}/{name} has apiVersion, kind and metadata.name")
        R.check("namespace" not in (doc.get("metadata") or {}),
                f"{kind}/{name} sets no namespace (the manifests are namespace-agnostic)")
        for fields in REQUIRED_FIELDS.get(kind, [("spec",)]):
            R.check(dig(doc, *fields) not in (None, [], {}),
                    f"{kind}/{name} has {'.'.join(fields)}")
        by_kind.setdefault(kind, []).append((path, doc))

    # Secrets and their keys (the example Secret is where they are defined).
    secrets = {}
    for _, doc in by_kind.get("Secret", []):
        keys = set((doc.get("data") or {}).keys()) | set((doc.get("stringData") or {}).keys())
        secrets[doc["metadata"]["name"]] = keys
        R.check(bool(keys), f"Secret/{doc['metadata']['name']} defines keys", "no data")
        for key, value in (doc.get("stringData") or {}).items():
            # A template applied by mistake must not give a working token.
            R.check(bool(re.search(r"\s", str(value))) or len(str(value)) < 16,
                    f"Secret/{doc['metadata']['name']}: placeholder {key} is refused as a "
                    "token (holds spaces)", repr(value))

    services = {doc["metadata"]["name"]: doc for _, doc in by_kind.get("Service", [])}
    workloads = by_kind.get("StatefulSet", []) + by_kind.get("Deployment", [])
    commands = []  # (program, flags) of every container
    for path, doc in workloads:
        commands += check_workload(doc, secrets)

    # Every Service selects the pods of some workload, on ports they declare.
    for name, svc in services.items():
        selector = dig(svc, "spec", "selector") or {}
        targets = [w for _, w in workloads
                   if selector and selector.items() <= (dig(w, "spec", "template", "metadata",
                                                            "labels") or {}).items()]
        if not R.check(bool(targets), f"Service/{name} selects the pods of a workload",
                       f"selector {selector}"):
            continue
        declared = {}
        for w in targets:
            for c in dig(w, "spec", "template", "spec", "containers") or []:
                for p in c.get("ports") or []:
                    declared[p.get("name")] = p.get("containerPort")
                    declared[p.get("containerPort")] = p.get("containerPort")
        for p in dig(svc, "spec", "ports") or []:
            target = p.get("targetPort", p.get("port"))
            R.check(target in declared,
                    f"Service/{name} port {p.get('name')} targets a declared container port",
                    f"targetPort {target!r}; declared {sorted(map(str, declared))}")
        annotations = dig(svc, "metadata", "annotations") or {}
        if annotations.get("prometheus.io/scrape") == "true":
            port = number(annotations.get("prometheus.io/port"))
            ports = [p.get("port") for p in dig(svc, "spec", "ports") or []]
            R.check(port in ports, f"Service/{name}: prometheus.io/port is one of its ports",
                    f"{annotations.get('prometheus.io/port')} not in {ports}")

    # The coordinator: one StatefulSet, one replica, a headless governing Service.
    for _, sts in by_kind.get("StatefulSet", []):
        name = sts["metadata"]["name"]
        R.check(dig(sts, "spec", "replicas") == 1,
                f"StatefulSet/{name} has exactly 1 replica (one SQLite writer)",
                f"replicas {dig(sts, 'spec', 'replicas')}")
        governing = services.get(dig(sts, "spec", "serviceName"))
        R.check(governing is not None and dig(governing, "spec", "clusterIP") == "None",
                f"StatefulSet/{name}: serviceName names a headless Service",
                str(dig(sts, "spec", "serviceName")))
        R.check(bool(dig(sts, "spec", "volumeClaimTemplates")),
                f"StatefulSet/{name} has volumeClaimTemplates for its database")

    programs = {program for program, _ in commands}
    for program in ("clpsweep-server", "clpsweep-worker"):
        R.check(program in programs, f"a workload runs {program}", f"found {sorted(programs)}")

    # The worker dials a Service port that leads to the coordinator's --listen.
    listen = {port_of(effective(p, f, "--listen")) for p, f in commands if p == "clpsweep-server"}
    for program, flags in commands:
        if program != "clpsweep-worker":
            continue
        address = str(flags.get("--coordinator", ""))
        host, _, port = address.rpartition(":")
        svc = services.get(host.split(".")[0])
        if not R.check(svc is not None, f"worker --coordinator {address} names a Service",
                       f"Services: {sorted(services)}"):
            continue
        ports = {str(p.get("port")): p.get("targetPort", p.get("port"))
                 for p in dig(svc, "spec", "ports") or []}
        R.check(port in ports, f"worker --coordinator port {port} is a port of Service/{host}",
                f"ports {sorted(ports)}")
        target = ports.get(port)
        named = {p.get("name"): p.get("containerPort")
                 for _, w in workloads
                 for c in dig(w, "spec", "template", "spec", "containers") or []
                 for p in c.get("ports") or []}
        target = named.get(target, target)
        R.check(target in listen, f"Service/{host} port {port} leads to the coordinator's "
                f"--listen port", f"targetPort {target}, --listen {sorted(map(str, listen))}")

    check_kustomization(kustomization, objects)


def check_workload(doc, secrets):
    """Checks a StatefulSet or Deployment; returns [(program, flags)] of its
    containers."""
    commands = []
    kind, name = doc["kind"], doc["metadata"]["name"]
    label = f"{kind}/{name}"
    selector = dig(doc, "spec", "selector", "matchLabels") or {}
    labels = dig(doc, "spec", "template", "metadata", "labels") or {}
    R.check(bool(selector) and selector.items() <= labels.items(),
            f"{label}: selector matches the pod template's labels",
            f"selector {selector}, labels {labels}")
    pod = dig(doc, "spec", "template", "spec") or {}
    security = pod.get("securityContext") or {}
    R.check(security.get("runAsNonRoot") is True and security.get("runAsUser") == UID,
            f"{label}: pods run as non-root uid {UID}",
            f"securityContext {security}")
    if kind == "StatefulSet":
        R.check(security.get("fsGroup") == UID, f"{label}: fsGroup {UID} (volume ownership)",
                f"fsGroup {security.get('fsGroup')}")

    volumes = {v.get("name"): v for v in pod.get("volumes") or []}
    claims = {dig(t, "metadata", "name") for t in dig(doc, "spec", "volumeClaimTemplates") or []}
    for vname, volume in volumes.items():
        secret = volume.get("secret")
        if not secret:
            continue
        sname = secret.get("secretName")
        if not R.check(sname in secrets, f"{label}: volume {vname} names a Secret in deploy/k8s",
                       f"{sname!r}; defined: {sorted(secrets)}"):
            continue
        for item in secret.get("items") or []:
            R.check(item.get("key") in secrets[sname],
                    f"{label}: volume {vname} key {item.get('key')} exists in Secret/{sname}")

    grace_period = pod.get("terminationGracePeriodSeconds")
    for c in pod.get("containers") or []:
        cname = f"{label} container {c.get('name')}"
        R.check(bool(c.get("image")), f"{cname} has an image")
        for env in c.get("env") or []:
            ref = dig(env, "valueFrom", "secretKeyRef")
            if ref:
                R.check(ref.get("name") in secrets and ref.get("key") in secrets[ref.get("name")],
                        f"{cname}: env {env.get('name')} reads a defined Secret key", str(ref))
            R.check("TOKEN" not in str(env.get("name", "")).upper(),
                    f"{cname}: no token in the environment ({env.get('name')})")
        mounts = {}
        for m in c.get("volumeMounts") or []:
            R.check(m.get("name") in volumes or m.get("name") in claims,
                    f"{cname}: volumeMount {m.get('name')} names a volume or claim")
            mounts[m.get("mountPath")] = m.get("name")
        ports = {}
        for p in c.get("ports") or []:
            ports[p.get("name")] = p.get("containerPort")
            ports[p.get("containerPort")] = p.get("containerPort")

        parsed = parse_command((c.get("command") or []) + (c.get("args") or []), cname)
        if not parsed:
            R.fail(f"{cname} runs one of the clpsweep programs", str(c.get("command")))
            continue
        program, flags = parsed
        commands.append(parsed)
        served = {}
        if program == "clpsweep-server":
            served["--listen"] = port_of(effective(program, flags, "--listen"))
            if "--metrics-listen" in flags:
                served["--metrics-listen"] = port_of(flags["--metrics-listen"])
            shutdown = number(effective(program, flags, "--shutdown-grace"))
            R.check(shutdown is not None and grace_period is not None and grace_period > shutdown,
                    f"{cname}: terminationGracePeriodSeconds {grace_period} > --shutdown-grace "
                    f"{shutdown}")
            db = flags.get("--db", "")
            mount = next((p for p in mounts if str(db).startswith(p.rstrip("/") + "/")), None)
            R.check(mount is not None and mounts[mount] in claims,
                    f"{cname}: --db {db} is on a volumeClaimTemplate's mount",
                    f"mounts {mounts}, claims {sorted(claims)}")
            R.check("--metrics-listen" in flags, f"{cname} serves metrics (--metrics-listen)")
        elif program == "clpsweep-worker":
            if "--health-listen" in flags:
                served["--health-listen"] = port_of(flags["--health-listen"])
            threads = number(effective(program, flags, "--threads"))
            request = cpu_cores(dig(c, "resources", "requests", "cpu"))
            limit = cpu_cores(dig(c, "resources", "limits", "cpu"))
            R.check(threads is not None and threads > 0 and request == limit == threads,
                    f"{cname}: cpu request == cpu limit == --threads",
                    f"request {request}, limit {limit}, --threads {threads}")
            grace = number(effective(program, flags, "--grace"))
            R.check(grace is not None and grace_period is not None
                    and grace_period > grace + UPLOAD_ALLOWANCE_S,
                    f"{cname}: terminationGracePeriodSeconds {grace_period} > --grace {grace} "
                    f"+ {UPLOAD_ALLOWANCE_S} s for uploads")
            R.check("--health-listen" in flags, f"{cname} serves health (--health-listen)")

        for flag, port in served.items():
            R.check(port in ports, f"{cname}: the {flag} port {port} is a declared containerPort",
                    f"declared {sorted(str(k) for k in ports)}")
        for probe_name in ("startupProbe", "readinessProbe", "livenessProbe"):
            probe = c.get(probe_name)
            if not probe:
                continue
            grpc = probe.get("grpc")
            R.check(grpc is not None, f"{cname}: {probe_name} is a native gRPC probe",
                    str(probe))
            if grpc is None:
                continue
            port = ports.get(grpc.get("port"))
            grpc_ports = [served.get("--listen"), served.get("--health-listen")]
            R.check(port is not None and port in grpc_ports,
                    f"{cname}: {probe_name} port {grpc.get('port')} is declared and served "
                    "by the program's gRPC health service",
                    f"declared {sorted(str(k) for k in ports)}, gRPC served {grpc_ports}")
        if program == "clpsweep-worker":
            R.check(c.get("readinessProbe") is not None, f"{cname} has a readinessProbe")
        if program == "clpsweep-server":
            R.check(c.get("readinessProbe") is not None and c.get("livenessProbe") is not None,
                    f"{cname} has readiness and liveness probes")

        # Token files are read from a mounted Secret, item by item.
        for flag in ("--client-token-file", "--worker-token-file", "--token-file"):
            if flag not in flags:
                continue
            path = str(flags[flag])
            directory, base = path.rsplit("/", 1)
            vname = mounts.get(directory)
            secret = dig(volumes.get(vname) or {}, "secret")
            if not R.check(secret is not None, f"{cname}: {flag} {path} is in a mounted Secret",
                           f"mounts {mounts}"):
                continue
            items = secret.get("items")
            names = ({i.get("path") for i in items} if items
                     else secrets.get(secret.get("secretName"), set()))
            R.check(base in names, f"{cname}: {flag} file {base} is a key of the mounted Secret",
                    f"files {sorted(names)}")
    return commands


def check_kustomization(kustomization, objects):
    if not R.check(kustomization is not None, "deploy/k8s has a kustomization.yaml"):
        return
    path, doc = kustomization
    resources = doc.get("resources") or []
    R.check("namespace" not in doc, "the kustomization sets no namespace")
    for r in resources:
        R.check((path.parent / r).exists(), f"kustomization resource {r} exists")
    manifest_files = {p.name for p, d in objects if d.get("kind") != "Secret"}
    secret_files = {p.name for p, d in objects if d.get("kind") == "Secret"}
    R.check(manifest_files <= set(resources), "the kustomization lists every manifest",
            f"missing {sorted(manifest_files - set(resources))}")
    R.check(not (secret_files & set(resources)),
            "the kustomization leaves the Secret template out (it is created by hand)",
            f"listed {sorted(secret_files & set(resources))}")

    kubectl = shutil.which("kubectl")
    if not kubectl:
        R.skip("kubectl kustomize deploy/k8s", "kubectl is not on PATH")
        return
    done = run([kubectl, "kustomize", str(path.parent)])
    if not R.check(done.returncode == 0, "`kubectl kustomize deploy/k8s` builds",
                   done.stderr.strip()[:500]):
        return
    built = {(d.get("kind"), dig(d, "metadata", "name"))
             for d in yaml.safe_load_all(done.stdout) if d}
    expected = {(d.get("kind"), dig(d, "metadata", "name")) for p, d in objects
                if p.name in resources}
    R.check(built == expected, "kustomize emits exactly the listed objects",
            f"built {sorted(built)}, expected {sorted(expected)}")


# ---------------------------------------------------------------- Dockerfile

def dockerfile_instructions(text):
    """[(INSTRUCTION, arguments)] with comments dropped and continuations
    joined."""
    out, pending = [], ""
    for line in text.splitlines():
        if not pending and (not line.strip() or line.lstrip().startswith("#")):
            continue
        if pending and (not line.strip() or line.lstrip().startswith("#")):
            continue
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        pending += line
        word, _, rest = pending.strip().partition(" ")
        out.append((word.upper(), rest.strip()))
        pending = ""
    return out


def apt_packages(run_argument):
    """The packages of every `apt-get install` in a RUN line."""
    packages = []
    for command in re.split(r"&&|;|\|\|", run_argument):
        words = command.split()
        if "apt-get" in words and "install" in words:
            after = words[words.index("install") + 1:]
            packages += [w for w in after if not w.startswith("-") and "=" not in w]
    return packages


def shared_library_packages():
    """{package: [libraries]} owning what the three binaries link, or None
    when ldd or dpkg is missing."""
    if not shutil.which("ldd") or not shutil.which("dpkg"):
        return None
    libraries = set()
    for name, path in PROGRAMS.items():
        done = run(["ldd", path])
        if not R.check(done.returncode == 0, f"ldd {name}", done.stderr.strip()):
            continue
        missing = [line.split()[0] for line in done.stdout.splitlines() if "not found" in line]
        R.check(not missing, f"{name} finds every shared library here", ", ".join(missing))
        for line in done.stdout.splitlines():
            m = re.search(r"=>\s+(/\S+)", line) or re.match(r"\s*(/\S+)", line)
            if m:
                libraries.add(m.group(1))
    # One dpkg -S for every spelling of every path: Debian 12 is merged-/usr
    # and dpkg knows each file under one of /lib and /usr/lib only.
    spellings = {}
    for lib in libraries:
        for c in {lib, os.path.realpath(lib)}:
            for spelling in (c, c[4:] if c.startswith("/usr/") else "/usr" + c):
                spellings.setdefault(spelling, lib)
    done = run(["dpkg", "-S", *sorted(spellings)])
    owner_of = {}
    for line in done.stdout.splitlines():
        package, _, path = line.partition(": ")
        if path.strip() in spellings:
            owner_of[spellings[path.strip()]] = package.split(":")[0].strip()
    owners, unowned = {}, []
    for lib in sorted(libraries):
        if lib in owner_of:
            owners.setdefault(owner_of[lib], []).append(os.path.basename(lib))
        else:
            unowned.append(lib)
    R.check(not unowned, f"each of the {len(libraries)} linked libraries belongs to a Debian "
            "package (dpkg -S)", ", ".join(unowned))
    return owners


_base_packages = None


def base_packages():
    """The Essential packages and everything they depend on, from this
    system's dpkg database: what every Debian 12 image, debian:12-slim
    included, already holds (libc6, libgcc-s1, zlib1g, ...)."""
    global _base_packages
    if _base_packages is not None:
        return _base_packages
    done = run(["dpkg-query", "-W", "-f=${Package}\t${Essential}\t${Pre-Depends}, ${Depends}\n"])
    graph, essential = {}, set()
    for line in done.stdout.splitlines():
        name, flag, depends = (line.split("\t") + ["", ""])[:3]
        # The first alternative of each dependency, without version or arch.
        graph[name] = [re.split(r"[\s(:]", d.split("|")[0].strip())[0]
                       for d in depends.split(",") if d.strip()]
        if flag == "yes":
            essential.add(name)
    seen, todo = set(), list(essential)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        todo += graph.get(name, [])
    _base_packages = seen
    return seen


def check_dockerfile():
    R.begin("Docker: deploy/docker/Dockerfile")
    path = DEPLOY / "docker" / "Dockerfile"
    if not R.check(path.is_file(), "deploy/docker/Dockerfile exists"):
        return
    instructions = dockerfile_instructions(path.read_text())
    stages = []  # {"from", "name", "instructions"}
    for word, args in instructions:
        if word == "FROM":
            parts = args.split()
            name = parts[2] if len(parts) >= 3 and parts[1].upper() == "AS" else None
            stages.append({"from": parts[0], "name": name, "ins": []})
        elif stages:
            stages[-1]["ins"].append((word, args))
    if not R.check(len(stages) >= 2, "multi-stage (a build and a runtime stage)",
                   f"{len(stages)} stage(s)"):
        return
    build, final = stages[0], stages[-1]
    R.check(build["from"] in ("debian:12", "debian:bookworm") and build["name"],
            "the build stage is a named stage FROM debian:12", build["from"])
    R.check(final["from"] in ("debian:12-slim", "debian:bookworm-slim"),
            "the final stage is FROM debian:12-slim", final["from"])

    build_runs = " && ".join(a for w, a in build["ins"] if w == "RUN")
    for needle in ("-G Ninja", "-DCMAKE_BUILD_TYPE=Release", "-DCLPSWEEP_BUILD_TESTS=OFF",
                   "-DCLPSWEEP_BUILD_BENCHMARKS=OFF", "cmake --install build --prefix /usr/local"):
        R.check(needle in build_runs, f"the build stage runs cmake with {needle}")
    target = re.search(r"--target((?:\s+[\w-]+)+)", build_runs)
    targets = set(target.group(1).split()) if target else set()
    R.check(set(PROGRAMS) <= targets, "the build stage builds the three programs",
            f"--target {sorted(targets)}")

    # The sources: what the top CMakeLists.txt adds (tests and benchmarks are
    # off) and what any of it reads from ${PROJECT_SOURCE_DIR}.
    copied = set()
    for w, a in build["ins"]:
        if w in ("COPY", "ADD") and "--from" not in a:
            for source in shlex.split(a)[:-1]:
                copied.add(source.strip("./").split("/")[0] or ".")
    if "." not in copied:
        top = (SRC / "CMakeLists.txt").read_text()
        needed = set(re.findall(r"add_subdirectory\((\w+)\)", top)) - {"tests", "bench"}
        for d in sorted(needed):
            cmake_files = (SRC / d).rglob("CMakeLists.txt") if (SRC / d).is_dir() else []
            for f in cmake_files:
                needed |= set(re.findall(r"\$\{PROJECT_SOURCE_DIR\}/(\w+)", f.read_text()))
        needed |= {"CMakeLists.txt"}
        if (SRC / "cmake").is_dir():
            needed.add("cmake")
        R.check(needed <= copied, "the build stage copies every source folder the build reads",
                f"missing {sorted(needed - copied)}")

    # Build dependencies: the development packages and build tools of
    # scripts/setup-debian.sh, less those only the tests and benchmarks use.
    build_packages = set()
    for w, a in build["ins"]:
        if w == "RUN":
            build_packages |= set(apt_packages(a))
    setup = (SRC / "scripts" / "setup-debian.sh").read_text()
    block = re.search(r"^packages=\((.*?)^\)", setup, re.S | re.M)
    listed = set()
    for line in (block.group(1).splitlines() if block else []):
        listed |= set(line.split("#", 1)[0].split())
    needed = {p for p in listed
              if (p.endswith("-dev") or p in BUILD_TOOLS) and p not in TEST_ONLY_DEV}
    R.check(bool(listed), "scripts/setup-debian.sh lists packages")
    R.check(needed <= build_packages,
            "the build stage installs the build dependencies of scripts/setup-debian.sh",
            f"missing {sorted(needed - build_packages)} (add them to the Dockerfile's build "
            "stage, or to TEST_ONLY_DEV in this test if only tests or benchmarks use them)")

    # The runtime stage.
    users = [a for w, a in final["ins"] if w == "USER"]
    user = users[-1].split(":")[0] if users else "root"
    R.check(user not in ("root", "0") and user in (str(UID), "clpsweep"),
            f"the final stage runs as the non-root user {UID}", f"USER {user}")
    if user == "clpsweep":
        R.check(f"--uid {UID}" in " ".join(a for w, a in final["ins"] if w == "RUN"),
                f"user clpsweep has uid {UID}")
    for program in PROGRAMS:
        R.check(any(w == "COPY" and re.search(rf"--from={re.escape(build['name'] or '')}\s", a)
                    and re.search(rf"/usr/local/bin/{re.escape(program)}\s", a)
                    for w, a in final["ins"]),
                f"the final stage copies /usr/local/bin/{program} from the build stage")
    exposed = {int(p.split("/")[0]) for w, a in final["ins"] if w == "EXPOSE" for p in a.split()}
    R.check({7461, 9461} <= exposed, "the final stage exposes 7461 and 9461", str(exposed))
    volumes = " ".join(a for w, a in final["ins"] if w == "VOLUME")
    R.check("/var/lib/clpsweep" in volumes, "the final stage declares VOLUME /var/lib/clpsweep")
    workdirs = [a for w, a in final["ins"] if w == "WORKDIR"]
    R.check(workdirs and workdirs[-1] == "/var/lib/clpsweep", "WORKDIR /var/lib/clpsweep")

    runtime = set()
    for w, a in final["ins"]:
        if w == "RUN":
            runtime |= set(apt_packages(a))
    R.check(not any(p.endswith("-dev") for p in runtime), "no -dev package in the runtime stage",
            str(sorted(p for p in runtime if p.endswith("-dev"))))
    owners = shared_library_packages()
    if owners is None:
        R.skip("runtime packages cover the linked libraries", "ldd or dpkg is not available")
    else:
        base = base_packages()
        needed = {p for p in owners if p not in base}
        missing = {p: owners[p] for p in sorted(needed - runtime)}
        R.check(not missing, f"the runtime stage installs the {len(needed)} packages owning "
                "the binaries' shared libraries",
                "; ".join(f"{p} ({', '.join(libs[:3])})" for p, libs in missing.items()))
        extra = runtime - set(owners)
        if extra:
            R.note(f"runtime packages not linked by the current binaries: {sorted(extra)}")
        R.note("already in every Debian image: "
               + ", ".join(sorted(p for p in owners if p in base)))

    apt_cache = shutil.which("apt-cache")
    named = sorted(runtime | build_packages)
    known = set()
    if apt_cache:
        done = run([apt_cache, "show", "--no-all-versions", "libc6", *named])
        known = set(re.findall(r"^Package: (\S+)", done.stdout, re.M))
    if "libc6" not in known:
        R.skip("every package named exists in Debian", "apt-cache has no package lists")
    else:
        unknown = [p for p in named if p not in known]
        R.check(not unknown, f"the {len(named)} packages named are Debian packages "
                "(apt-cache show)", ", ".join(unknown))


# ------------------------------------------------------------------- compose

def seconds(duration):
    """'90s', '1m30s', '2min', '120', 90 -> seconds (float); None if unknown."""
    if isinstance(duration, (int, float)):
        return float(duration)
    text = str(duration).strip().replace(" ", "")
    if re.fullmatch(r"\d+(\.\d+)?", text):
        return float(text)
    units = {"h": 3600, "m": 60, "min": 60, "s": 1, "sec": 1, "ms": 0.001, "us": 1e-6}
    total, pos = 0.0, 0
    for m in re.finditer(r"(\d+(?:\.\d+)?)(min|sec|ms|us|h|m|s)", text):
        if m.start() != pos:
            return None
        total += float(m.group(1)) * units[m.group(2)]
        pos = m.end()
    return total if pos == len(text) and pos else None


def command_list(value):
    if value is None:
        return []
    return shlex.split(value) if isinstance(value, str) else [str(v) for v in value]


def check_compose():
    R.begin("Docker: deploy/docker/compose.yaml")
    path = DEPLOY / "docker" / "compose.yaml"
    if not R.check(path.is_file(), "deploy/docker/compose.yaml exists"):
        return
    docs = load_yaml_documents(path)
    if not R.check(len(docs) == 1 and isinstance(docs[0], dict), "compose.yaml is one mapping"):
        return
    compose = docs[0]
    services = compose.get("services") or {}
    top_secrets = compose.get("secrets") or {}
    named_volumes = set((compose.get("volumes") or {}).keys())
    for name in ("coordinator", "worker"):
        R.check(name in services, f"service {name} exists", f"services: {sorted(services)}")
    images = {s.get("image") for s in services.values()}
    R.check(len(images) == 1 and None not in images, "every service uses the one image",
            str(images))
    for sname, secret in top_secrets.items():
        R.check(isinstance(secret, dict) and "file" in secret,
                f"secret {sname} is read from a file", str(secret))
    build = next((s.get("build") for s in services.values() if s.get("build")), None)
    if R.check(isinstance(build, dict), "the image is built from the Dockerfile"):
        context = (path.parent / build.get("context", ".")).resolve()
        R.check((context / build.get("dockerfile", "Dockerfile")).is_file(),
                "build.context + build.dockerfile name deploy/docker/Dockerfile",
                f"{context} / {build.get('dockerfile')}")

    listen_port = None
    for sname, service in services.items():
        where = f"service {sname}"
        environment = service.get("environment") or {}
        names = (environment.keys() if isinstance(environment, dict)
                 else [e.split("=")[0] for e in environment])
        R.check(not [n for n in names if "TOKEN" in n.upper()],
                f"{where}: no token in the environment", str(list(names)))
        mounted = {(s if isinstance(s, str) else s.get("source")):
                   (s if isinstance(s, str) else s.get("target") or s.get("source"))
                   for s in service.get("secrets") or []}
        for s in mounted:
            R.check(s in top_secrets, f"{where}: secret {s} is defined at the top level")
        argv = command_list(service.get("entrypoint")) + command_list(service.get("command"))
        if argv[:2] == ["/bin/sh", "-c"] and len(argv) > 2:
            # A wrapper script: check the clpsweep command inside it with the
            # service's command as its arguments.
            script = argv[2].replace("$$@", "$@")
            inner = shlex.split(script)
            if inner and inner[0] == "exec":
                inner = inner[1:]
            rest = command_list(service.get("command"))
            argv = [a for w in inner for a in (rest if w == "$@" else [w])]
        parsed = parse_command(argv, where)
        if not parsed:
            R.fail(f"{where} runs one of the clpsweep programs", " ".join(argv))
            continue
        program, flags = parsed
        for flag in ("--client-token-file", "--worker-token-file", "--token-file"):
            if flag in flags:
                file = str(flags[flag])
                R.check(file.startswith("/run/secrets/") and file[len("/run/secrets/"):]
                        in mounted.values(),
                        f"{where}: {flag} {file} is one of its mounted secrets",
                        f"mounted {sorted(mounted.values())}")
        if program == "clpsweep-server":
            listen_port = port_of(effective(program, flags, "--listen"))
            db = str(flags.get("--db", ""))
            mounts = [str(v).split(":") for v in service.get("volumes") or []]
            R.check(any(len(m) >= 2 and m[0] in named_volumes and db.startswith(m[1] + "/")
                        for m in mounts),
                    f"{where}: --db {db} is on a named volume", str(service.get("volumes")))
            R.check(bool(service.get("healthcheck")), f"{where} has a healthcheck")
            test = command_list(dig(service, "healthcheck", "test"))
            if test[:1] in (["CMD"], ["CMD-SHELL"]):
                test = test[1:] if test[0] == "CMD" else shlex.split(" ".join(test[1:]))
            parsed_test = parse_command(test, f"{where} healthcheck")
            if parsed_test and parsed_test[0] == "clpsweep":
                R.check(port_of(parsed_test[1].get("--server", "")) == listen_port,
                        f"{where}: the healthcheck dials the --listen port {listen_port}")
                token = str(parsed_test[1].get("--token-file", ""))
                R.check(token[len("/run/secrets/"):] in mounted.values(),
                        f"{where}: the healthcheck's token file is mounted", token)
            shutdown = number(effective(program, flags, "--shutdown-grace"))
            stop = seconds(service.get("stop_grace_period", "10s"))
            R.check(stop is not None and shutdown is not None and stop > shutdown,
                    f"{where}: stop_grace_period {stop} s > --shutdown-grace {shutdown} s")
        elif program == "clpsweep-worker":
            R.check("container_name" not in service and not service.get("ports"),
                    f"{where} can be scaled (no container_name, no published ports)")
            grace = number(effective(program, flags, "--grace"))
            stop = seconds(service.get("stop_grace_period", "10s"))
            R.check(stop is not None and grace is not None
                    and stop > grace + UPLOAD_ALLOWANCE_S,
                    f"{where}: stop_grace_period {stop} s > --grace {grace} s + "
                    f"{UPLOAD_ALLOWANCE_S} s for uploads")
            threads = number(effective(program, flags, "--threads"))
            if "cpus" in service:
                R.check(number(service["cpus"]) == threads,
                        f"{where}: cpus == --threads", f"cpus {service['cpus']}, "
                        f"--threads {threads}")
            address = str(flags.get("--coordinator", ""))
            host = address.rsplit(":", 1)[0]
            R.check(host in services and services[host] is not service,
                    f"{where}: --coordinator {address} names a service")
            if host in services:
                depends = service.get("depends_on") or {}
                R.check(host in depends, f"{where} depends on {host}")

    if listen_port is not None:
        for sname, service in services.items():
            argv = command_list(service.get("command"))
            if argv[:1] == ["clpsweep-worker"] and "--coordinator" in argv:
                address = argv[argv.index("--coordinator") + 1]
                R.check(port_of(address) == listen_port,
                        f"service {sname} dials the coordinator's --listen port {listen_port}",
                        address)

    compose_bin = shutil.which("docker-compose")
    if not compose_bin:
        R.skip("docker-compose config -q", "docker-compose is not on PATH "
               "(Debian: apt-get install docker-compose)")
    else:
        done = run([compose_bin, "-f", str(path), "config", "-q"])
        R.check(done.returncode == 0, "`docker-compose -f deploy/docker/compose.yaml config -q`",
                (done.stderr or done.stdout).strip()[:500])


# ------------------------------------------------------------------- systemd

def parse_unit(text):
    """{section: [(key, value)]} of a unit file, continuations joined."""
    sections, current, pending = {}, None, ""
    for line in text.splitlines():
        if not pending and (not line.strip() or line.lstrip()[:1] in "#;"):
            continue
        if pending and line.lstrip()[:1] in "#;":
            continue
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        line, pending = pending + line, ""
        stripped = line.strip()
        if stripped.startswith("[") and stripped.endswith("]"):
            current = stripped[1:-1]
            sections.setdefault(current, [])
        elif "=" in stripped and current:
            key, _, value = stripped.partition("=")
            sections[current].append((key.strip(), value.strip()))
    return sections


def values(section, key):
    return [v for k, v in section if k == key]


def one(section, key):
    found = values(section, key)
    return found[-1] if found else None


def check_systemd():
    R.begin("systemd: deploy/systemd")
    directory = DEPLOY / "systemd"
    units = sorted(directory.glob("*.service"))
    if not R.check(bool(units), "deploy/systemd holds .service units"):
        return
    seen = set()
    for unit in units:
        sections = parse_unit(unit.read_text())
        service = sections.get("Service", [])
        label = unit.name
        exec_start = one(service, "ExecStart") or ""
        argv = shlex.split(exec_start.lstrip("-@+!:"))
        R.check(bool(argv) and argv[0].startswith("/usr/local/bin/"),
                f"{label}: ExecStart runs a program in /usr/local/bin", exec_start[:80])
        instance_argv = [a.replace("%i", "coordinator.example.org") for a in argv]
        parsed = parse_command(instance_argv, label)
        if not parsed:
            R.fail(f"{label} runs one of the clpsweep programs", exec_start[:80])
            continue
        program, flags = parsed
        seen.add(program)
        credentials = {v.split(":", 1)[0] for v in values(service, "LoadCredential")}
        for flag in ("--client-token-file", "--worker-token-file", "--token-file"):
            if flag not in flags:
                continue
            value = str(flags[flag])
            m = re.fullmatch(r"\$\{CREDENTIALS_DIRECTORY\}/([\w.-]+)|%d/([\w.-]+)", value)
            R.check(m is not None and (m.group(1) or m.group(2)) in credentials,
                    f"{label}: {flag} reads a LoadCredential= credential",
                    f"{value}; credentials {sorted(credentials)}")
        R.check(not [v for v in values(service, "Environment") if "TOKEN" in v.upper()]
                and not values(service, "EnvironmentFile"),
                f"{label}: no token in Environment= and no EnvironmentFile=")
        R.check(one(service, "DynamicUser") == "yes" or one(service, "User") == "clpsweep",
                f"{label}: runs as DynamicUser or the clpsweep user")
        expected = {"Restart": "on-failure", "KillSignal": "SIGTERM", "NoNewPrivileges": "yes",
                    "ProtectSystem": "strict", "PrivateTmp": "yes"}
        for key, value in expected.items():
            R.check(one(service, key) == value, f"{label}: {key}={value}",
                    f"found {one(service, key)}")
        R.check(one(service, "ProtectHome") in ("yes", "read-only", "tmpfs"),
                f"{label}: ProtectHome", f"found {one(service, 'ProtectHome')}")
        R.check(bool(values(sections.get("Install", []), "WantedBy")),
                f"{label}: [Install] WantedBy=")
        stop = seconds(one(service, "TimeoutStopSec") or "90")
        if program == "clpsweep-server":
            R.check(one(service, "StateDirectory") == "clpsweep",
                    f"{label}: StateDirectory=clpsweep")
            R.check(str(flags.get("--db", "")).startswith("/var/lib/clpsweep/"),
                    f"{label}: --db is in the state directory", str(flags.get("--db")))
            shutdown = number(effective(program, flags, "--shutdown-grace"))
            R.check(stop is not None and shutdown is not None and stop > shutdown,
                    f"{label}: TimeoutStopSec {stop} s > --shutdown-grace {shutdown} s")
        elif program == "clpsweep-worker":
            grace = number(effective(program, flags, "--grace"))
            R.check(stop is not None and grace is not None and stop > grace + UPLOAD_ALLOWANCE_S,
                    f"{label}: TimeoutStopSec {stop} s > --grace {grace} s + "
                    f"{UPLOAD_ALLOWANCE_S} s for uploads")
    for program in ("clpsweep-server", "clpsweep-worker"):
        R.check(program in seen, f"a unit runs {program}")

    analyze = shutil.which("systemd-analyze")
    if not analyze:
        R.skip("systemd-analyze verify", "systemd-analyze is not on PATH")
        return
    with tempfile.TemporaryDirectory(prefix="clpsweep-units-") as tmp:
        copies = []
        for unit in units:
            # A template is verified as an instance; ExecStart points at the
            # binaries under test, which verify requires to exist.
            name = unit.name.replace("@.service", "@localhost.service")
            text = unit.read_text()
            for program, path in PROGRAMS.items():
                text = re.sub(rf"/usr/local/bin/{re.escape(program)}(?=\s|$)",
                              os.path.abspath(path), text)
            copy = Path(tmp) / name
            copy.write_text(text)
            copies.append(copy)
        done = run([analyze, "verify", *map(str, copies)], cwd=tmp)
        output = (done.stdout + done.stderr).strip()
        # verify exits 0 even for unknown keys and bad values: any line about
        # our units is a failure.
        ours = [line for line in output.splitlines()
                if any(c.name in line or str(c) in line for c in copies)]
        others = [line for line in output.splitlines() if line not in ours]
        for line in others:
            R.note(f"systemd-analyze verify: {line}")
        R.check(done.returncode == 0 and not ours,
                f"`systemd-analyze verify` accepts {', '.join(c.name for c in copies)}",
                " | ".join(ours) or f"exit {done.returncode}: {output[:300]}")

        probe = run([analyze, "security", "--offline=yes", str(copies[0])], cwd=tmp)
        if probe.returncode != 0 and "offline" in (probe.stderr + probe.stdout):
            R.skip("systemd-analyze security --offline", "this systemd has no --offline")
            return
        for copy in copies:
            done = run([analyze, "security", "--offline=yes",
                        f"--threshold={SECURITY_THRESHOLD}", str(copy)], cwd=tmp)
            level = re.search(r"Overall exposure level for \S+: ([\d.]+)", done.stdout)
            R.check(done.returncode == 0,
                    f"{copy.name}: systemd-analyze security exposure "
                    f"{level.group(1) if level else '?'} <= {SECURITY_THRESHOLD / 10}",
                    (done.stderr or "").strip()[:300])


# ----------------------------------------------------------------- the READMEs

def code_commands(text):
    """Command lines of the three programs in a Markdown file's indented or
    fenced code blocks, continuations joined, cut at ;, |, && and #."""
    lines, in_fence, joined = [], False, ""
    for line in text.splitlines():
        if line.strip().startswith("```"):
            in_fence = not in_fence
            continue
        if not (in_fence or line.startswith("    ")):
            joined = ""
            continue
        if line.rstrip().endswith("\\"):
            joined += line.rstrip()[:-1] + " "
            continue
        lines.append(joined + line)
        joined = ""
    commands = []
    for line in lines:
        for part in re.split(r"&&|;|\||\$\(|\)", line):
            part = part.split(" #")[0].strip()
            try:
                words = shlex.split(part)
            except ValueError:
                continue
            while words and (words[0] in ("sudo", "exec") or "=" in words[0]):
                words = words[1:]
            if words and os.path.basename(words[0]) in PROGRAMS:
                commands.append(words)
    return commands


def check_readmes():
    R.begin("READMEs: deploy/**/*.md")
    readmes = sorted(DEPLOY.rglob("*.md"))
    for required in ("README.md", "k8s/README.md"):
        R.check((DEPLOY / required).is_file(), f"deploy/{required} exists")
    for readme in readmes:
        text = readme.read_text()
        commands = code_commands(text)
        for argv in commands:
            parse_command(argv, f"{rel(readme)}: `{' '.join(argv[:2])} ...`")
        if commands:
            R.note(f"{rel(readme)}: {len(commands)} command lines checked")
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
            if re.match(r"\w+://", target):
                continue
            linked = (readme.parent / target).resolve()
            if linked.exists():
                R.check(True, f"{rel(readme)} links to {target}")
            else:
                R.fail(f"{rel(readme)} links to {target}", "no such file")
        for mention in set(re.findall(r"\b(docs/[\w.-]+\.md|server/[\w.-]+\.md)", text)):
            if (SRC / mention).exists():
                R.check(True, f"{rel(readme)} mentions {mention}, which exists")
            else:
                R.fail(f"{rel(readme)} mentions {mention}", "no such file")


def main():
    print(f"clpsweep deploy manifests, source {SRC}")
    for name, path in PROGRAMS.items():
        print(f"  {name}: {path}")
    check_kubernetes()
    check_dockerfile()
    check_compose()
    check_systemd()
    check_readmes()
    print(f"\n{R.passed} checks passed, {len(R.failures)} failed, {len(R.skipped)} skipped")
    for s in R.skipped:
        print(f"  skipped {s}")
    if R.failures:
        print("\nFAILED:")
        for f in R.failures:
            print(f"  {f}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
