"""The package as a newcomer installs and runs it: `pip install -e` into a
virtual environment that sees Debian's packages, the generated modules
found without environment variables, and a clear message, not a traceback,
when NumPy or matplotlib is missing."""

import os
import subprocess
import sys
import venv

import pytest

from clpsweep import _generate

HERE = os.path.dirname(os.path.abspath(__file__))
PACKAGE_ROOT = os.path.dirname(HERE)
REPO = os.path.dirname(os.path.dirname(PACKAGE_ROOT))


def _clean_env(**extra):
    """The environment without what ctest sets for the other tests."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("CLPSWEEP_PYTHON_GEN", "PYTHONPATH")}
    env.update(extra)
    return env


def test_pip_install_editable_in_a_venv_with_the_system_packages(tmp_path):
    where = tmp_path / "venv"
    venv.EnvBuilder(system_site_packages=True, with_pip=True).create(where)
    python = str(where / "bin" / "python")
    # --no-index: nothing may be fetched (the build backend is in the tree).
    done = subprocess.run([python, "-m", "pip", "install", "--no-index", "-e", PACKAGE_ROOT],
                          capture_output=True, text=True, cwd=tmp_path, env=_clean_env())
    assert done.returncode == 0, done.stdout + done.stderr
    # From elsewhere, with no variable set: the package, its generated
    # modules (the checkout's build, else generated into the cache) and a
    # stub.
    done = subprocess.run(
        [python, "-c", "import clpsweep, clpsweep._proto as p; p.pb2_grpc(); "
                       "print(clpsweep.__file__); print(clpsweep.GEN_DIR)"],
        capture_output=True, text=True, cwd=tmp_path,
        env=_clean_env(XDG_CACHE_HOME=str(tmp_path / "cache")))
    assert done.returncode == 0, done.stderr
    package_file, gen = done.stdout.split()
    assert package_file == os.path.join(PACKAGE_ROOT, "clpsweep", "__init__.py")
    assert gen in (os.path.join(REPO, "build", "client", "python", "gen"),) or \
        gen.startswith(str(tmp_path / "cache")), gen


def test_the_generated_modules_are_made_from_the_proto_when_none_are_found(tmp_path,
                                                                           monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    gen = _generate(os.path.join(REPO, "proto"))
    assert gen is not None and gen.startswith(str(tmp_path))
    for name in ("clpsweep_pb2.py", "clpsweep_pb2_grpc.py"):
        assert os.path.getsize(os.path.join(gen, "clpsweep", "v1", name)) > 0
    assert _generate(os.path.join(REPO, "proto")) == gen  # once per version of the proto


def _run_without(module, script, *args):
    """Runs `script` with `module` unimportable (as on a machine without it)."""
    code = (f"import runpy, sys; sys.modules[{module!r}] = None; "
            f"sys.argv = {[script, *args]!r}; runpy.run_path({script!r}, run_name='__main__')")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=_clean_env(PYTHONPATH=PACKAGE_ROOT,
                                         CLPSWEEP_PYTHON_GEN=os.environ.get(
                                             "CLPSWEEP_PYTHON_GEN", "")))


@pytest.mark.parametrize("module, args, message", [
    ("numpy", [], "needs NumPy: apt-get install python3-numpy"),
    ("matplotlib", ["--plot", "x.png"],
     "--plot needs matplotlib: apt-get install python3-matplotlib (nothing was submitted)"),
])
def test_a_missing_module_is_a_message_before_anything_is_submitted(module, args, message):
    script = os.path.join(PACKAGE_ROOT, "examples", "submit_and_plot.py")
    # A coordinator that is not there: reaching for it would be another error.
    done = _run_without(module, script, os.path.join(REPO, "examples", "small-sweep.json"),
                        "--server", "127.0.0.1:1", *args)
    assert done.returncode == 1, done.stdout + done.stderr
    assert message in done.stderr, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    assert "submitted" not in done.stdout.replace("nothing was submitted", "")
