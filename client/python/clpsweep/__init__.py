"""clpsweep: a Python client for the clpsweep sweep service.

    from clpsweep import Client
    c = Client("127.0.0.1:7461", token_file="client.token")
    sweep = c.submit("examples/small-sweep.json")
    c.wait(sweep)
    s = c.surface(sweep, "dim_c", x="r")       # one series per robot
    for series in s.series:
        print(series.labels, series.x, series.values)

The wire messages are generated from proto/clpsweep/v1/clpsweep.proto at build
time (never committed). protoc writes them as the package ``clpsweep.v1``
(``clpsweep/v1/clpsweep_pb2.py`` and ``clpsweep/v1/clpsweep_pb2_grpc.py``, the
latter importing ``clpsweep.v1.clpsweep_pb2``). That name is a subpackage of
this package: the generated ``clpsweep/`` folder is appended to this package's
``__path__``, so ``clpsweep.v1`` resolves into the generated tree and both our
imports and the generated module's own import work unchanged. The generated
tree is looked for in

1. ``$CLPSWEEP_PYTHON_GEN`` (the folder given to ``protoc --python_out``,
   e.g. ``build/client/python/gen``), else
2. ``clpsweep/_gen/`` next to this file, else
3. the checkout's CMake build, ``build/client/python/gen`` (what an editable
   install, ``pip install -e client/python``, finds), else
4. it is generated once from the checkout's proto with ``protoc`` and
   ``grpc_python_plugin`` (Debian: protobuf-compiler, protobuf-compiler-grpc)
   into ``$XDG_CACHE_HOME/clpsweep`` (``~/.cache/clpsweep``), keyed by the
   proto's SHA-256.
"""

import os as _os

__version__ = "0.1.0"

GEN_ENV = "CLPSWEEP_PYTHON_GEN"


def _has_modules(gen):
    return _os.path.isfile(_os.path.join(gen, "clpsweep", "v1", "clpsweep_pb2_grpc.py"))


def _generate(proto_root):
    """Generates the modules of proto_root/clpsweep/v1/clpsweep.proto into the
    user's cache (once per version of the proto); the folder, or None when
    protoc or its gRPC plugin is missing or fails."""
    import hashlib
    import shutil
    import subprocess
    import tempfile
    proto = _os.path.join(proto_root, "clpsweep", "v1", "clpsweep.proto")
    with open(proto, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()[:16]
    cache = _os.environ.get("XDG_CACHE_HOME") or _os.path.join(_os.path.expanduser("~"), ".cache")
    gen = _os.path.join(cache, "clpsweep", f"gen-{digest}")
    if _has_modules(gen):
        return gen
    protoc = shutil.which("protoc")
    plugin = shutil.which("grpc_python_plugin") or "/usr/bin/grpc_python_plugin"
    if protoc is None or not _os.path.isfile(plugin):
        return None
    _os.makedirs(_os.path.dirname(gen), exist_ok=True)
    staging = tempfile.mkdtemp(dir=_os.path.dirname(gen))
    try:
        subprocess.run([protoc, f"--python_out={staging}", f"--grpc_out={staging}",
                        f"--plugin=protoc-gen-grpc={plugin}", f"-I{proto_root}",
                        "clpsweep/v1/clpsweep.proto"], check=True, capture_output=True)
        _os.replace(staging, gen)  # whole or not at all; a racing twin may have won
    except (OSError, subprocess.CalledProcessError):
        shutil.rmtree(staging, ignore_errors=True)
        return gen if _has_modules(gen) else None
    return gen


def _gen_dir():
    env = _os.environ.get(GEN_ENV, "")
    if env:
        return _os.path.abspath(env)
    here = _os.path.dirname(_os.path.abspath(__file__))
    own = _os.path.join(here, "_gen")
    if _has_modules(own):
        return own
    checkout = _os.path.dirname(_os.path.dirname(_os.path.dirname(here)))  # client/python/clpsweep
    built = _os.path.join(checkout, "build", "client", "python", "gen")
    if _has_modules(built):
        return built
    proto_root = _os.path.join(checkout, "proto")
    if _os.path.isfile(_os.path.join(proto_root, "clpsweep", "v1", "clpsweep.proto")):
        generated = _generate(proto_root)
        if generated:
            return generated
    return own


GEN_DIR = _gen_dir()
# Mount the generated clpsweep/ (holding v1/) as a part of this package.
__path__.append(_os.path.join(GEN_DIR, "clpsweep"))  # noqa: F821 (package __path__)

from .errors import ClpsweepError  # noqa: E402
from .spec import spec_from_dict, load_spec  # noqa: E402
from .client import Client, Surface, Series, FINAL_STATES  # noqa: E402

__all__ = [
    "Client",
    "ClpsweepError",
    "Surface",
    "Series",
    "FINAL_STATES",
    "spec_from_dict",
    "load_spec",
    "GEN_DIR",
]
