"""Loads the generated protobuf and gRPC modules, with clear errors.

See the package docstring: the generated tree is mounted as the subpackage
``clpsweep.v1``, found in $CLPSWEEP_PYTHON_GEN or clpsweep/_gen/.
"""

import importlib
import os

from . import GEN_DIR, GEN_ENV

_HOW = (
    "generate them with\n"
    "  protoc --python_out=GEN --grpc_out=GEN "
    "--plugin=protoc-gen-grpc=/usr/bin/grpc_python_plugin "
    "-Iproto clpsweep/v1/clpsweep.proto\n"
    f"(the CMake build does this into build/client/python/gen) and set {GEN_ENV}=GEN, "
    "or generate into client/python/clpsweep/_gen"
)

_DEBIAN = (
    "install Debian's packages: apt-get install -y --no-install-recommends "
    "python3-grpcio python3-protobuf python3-numpy, and run /usr/bin/python3"
)


def _need(module, package):
    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise ImportError(f"clpsweep needs the Python module {module!r} ({package}): "
                          f"{e}; {_DEBIAN}") from e


def pb2():
    _need("google.protobuf", "python3-protobuf")
    path = os.path.join(GEN_DIR, "clpsweep", "v1", "clpsweep_pb2.py")
    if not os.path.isfile(path):
        raise ImportError(f"clpsweep: the generated protobuf modules are missing: no {path}; "
                          + _HOW)
    return importlib.import_module("clpsweep.v1.clpsweep_pb2")


def pb2_grpc():
    pb2()
    _need("grpc", "python3-grpcio")
    path = os.path.join(GEN_DIR, "clpsweep", "v1", "clpsweep_pb2_grpc.py")
    if not os.path.isfile(path):
        raise ImportError(f"clpsweep: the generated gRPC modules are missing: no {path}; " + _HOW)
    return importlib.import_module("clpsweep.v1.clpsweep_pb2_grpc")
