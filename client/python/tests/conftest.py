"""Shared set-up of the Python client's tests.

The binaries come from $CLPSWEEP_SERVER_BIN, $CLPSWEEP_WORKER_BIN and
$CLPSWEEP_CLIENT_BIN (ctest sets them), else from build/ of this checkout.
The generated modules come from $CLPSWEEP_PYTHON_GEN or clpsweep/_gen/.
A missing prerequisite fails the run with what to install; nothing is skipped.
"""

import importlib
import os
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
PACKAGE_ROOT = os.path.dirname(HERE)                      # client/python
REPO = os.path.dirname(os.path.dirname(PACKAGE_ROOT))     # the checkout
for path in (PACKAGE_ROOT, os.path.join(PACKAGE_ROOT, "examples")):
    if path not in sys.path:
        sys.path.insert(0, path)

_DEBIAN = ("apt-get install -y --no-install-recommends python3-grpcio python3-protobuf "
           "python3-numpy python3-pytest (scripts/setup-debian.sh installs them), and run the "
           "tests with /usr/bin/python3")


def pytest_configure(config):
    missing = []
    for module, package in (("grpc", "python3-grpcio"), ("google.protobuf", "python3-protobuf"),
                            ("numpy", "python3-numpy")):
        try:
            importlib.import_module(module)
        except ImportError as e:
            missing.append(f"{module} ({package}: {e})")
    if missing:
        raise pytest.UsageError(f"{sys.executable} lacks the Python modules "
                                f"{', '.join(missing)}: {_DEBIAN}")
    try:
        importlib.import_module("clpsweep")
    except ImportError as e:
        raise pytest.UsageError(f"cannot import the clpsweep package: {e}") from None


def binary(env, relative):
    path = os.environ.get(env) or os.path.join(REPO, "build", relative)
    if not os.access(path, os.X_OK):
        pytest.fail(f"no executable {path}: build the project or set {env}", pytrace=False)
    return path


@pytest.fixture(scope="session")
def server_bin():
    return binary("CLPSWEEP_SERVER_BIN", "server/clpsweep-server")


@pytest.fixture(scope="session")
def worker_bin():
    return binary("CLPSWEEP_WORKER_BIN", "worker/clpsweep-worker")


@pytest.fixture(scope="session")
def client_bin():
    return binary("CLPSWEEP_CLIENT_BIN", "client/clpsweep")
