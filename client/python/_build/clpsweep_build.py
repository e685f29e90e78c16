"""The build backend of the clpsweep package (PEP 517, and PEP 660 for
``pip install -e``), kept in the tree and needing nothing but the standard
library: pip builds a package in an isolated environment and would download
setuptools into it, which fails on a machine without the Python index. The
version is the package's own ``__version__``.

``build_editable`` makes a wheel holding one ``.pth`` file that puts
client/python on sys.path, so the package is imported from the checkout and
finds the generated modules of the checkout's build (clpsweep/__init__.py).
"""

import base64
import hashlib
import io
import os
import re
import tarfile
import zipfile

NAME = "clpsweep"
HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # client/python
TAG = "py3-none-any"


def _version():
    with open(os.path.join(HERE, NAME, "__init__.py"), encoding="utf-8") as f:
        return re.search(r'^__version__ = "([^"]+)"', f.read(), re.M).group(1)


def _metadata():
    return (f"Metadata-Version: 2.1\nName: {NAME}\nVersion: {_version()}\n"
            "Summary: Python client of the clpsweep sweep service\n"
            "Requires-Python: >=3.9\n").encode()


def _wheel(directory, files):
    """Writes a wheel of `files` ((name in the archive, bytes)) with its
    metadata and RECORD; returns its file name."""
    dist = f"{NAME}-{_version()}.dist-info"
    files = files + [(f"{dist}/METADATA", _metadata()),
                     (f"{dist}/WHEEL", b"Wheel-Version: 1.0\nGenerator: clpsweep_build\n"
                                       b"Root-Is-Purelib: true\nTag: " + TAG.encode() + b"\n")]
    name = f"{NAME}-{_version()}-{TAG}.whl"
    record = []
    with zipfile.ZipFile(os.path.join(directory, name), "w", zipfile.ZIP_DEFLATED) as z:
        for arcname, data in files:
            z.writestr(arcname, data)
            digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=")
            record.append(f"{arcname},sha256={digest.decode()},{len(data)}")
        record.append(f"{dist}/RECORD,,")
        z.writestr(f"{dist}/RECORD", "\n".join(record) + "\n")
    return name


def _package_files():
    files = []
    for root, dirs, names in os.walk(os.path.join(HERE, NAME)):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for n in sorted(names):
            if n.endswith(".pyc"):
                continue
            path = os.path.join(root, n)
            with open(path, "rb") as f:
                files.append((os.path.relpath(path, HERE).replace(os.sep, "/"), f.read()))
    return files


def get_requires_for_build_wheel(config_settings=None):
    return []


get_requires_for_build_editable = get_requires_for_build_wheel
get_requires_for_build_sdist = get_requires_for_build_wheel


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    return _wheel(wheel_directory, _package_files())


def build_editable(wheel_directory, config_settings=None, metadata_directory=None):
    return _wheel(wheel_directory, [(f"__editable__.{NAME}.pth", (HERE + "\n").encode())])


def build_sdist(sdist_directory, config_settings=None):
    base = f"{NAME}-{_version()}"
    name = f"{base}.tar.gz"
    with tarfile.open(os.path.join(sdist_directory, name), "w:gz") as tar:
        for arcname, data in _package_files() + [
                ("pyproject.toml", open(os.path.join(HERE, "pyproject.toml"), "rb").read()),
                ("_build/clpsweep_build.py", open(os.path.abspath(__file__), "rb").read()),
                ("PKG-INFO", _metadata())]:
            info = tarfile.TarInfo(f"{base}/{arcname}")
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return name
