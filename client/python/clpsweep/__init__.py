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
2. ``clpsweep/_gen/`` next to this file.
"""

import os as _os

__version__ = "0.1.0"

GEN_ENV = "CLPSWEEP_PYTHON_GEN"


def _gen_dir():
    env = _os.environ.get(GEN_ENV, "")
    if env:
        return _os.path.abspath(env)
    return _os.path.join(_os.path.dirname(_os.path.abspath(__file__)), "_gen")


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
