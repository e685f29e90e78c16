"""The Python client against a real coordinator and one worker on loopback."""

import json
import os
import secrets
import select
import signal
import socket
import subprocess
import time

import numpy as np
import pytest

import grpc  # conftest fails the run, with what to install, when it is missing
import clpsweep
from clpsweep import Client, ClpsweepError, _proto
from clpsweep.client import SweepTimeout

pb2 = _proto.pb2()

TINY = {
    "name": "py-tiny",
    "robots": [3, 4],
    "r": {"start": 0.5, "stop": 2.5, "step": 0.5},
    "rho": 0.1,
    "cycles": 10,
    "transient_cycles": 1,
}


def _stop(process, timeout=10):
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _log(path):
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            return f.read()[-4000:]
    except OSError:
        return ""


@pytest.fixture(scope="module")
def cluster(tmp_path_factory, server_bin, worker_bin):
    """A coordinator on 127.0.0.1 (port chosen by the OS) and one worker."""
    tmp = tmp_path_factory.mktemp("cluster")
    client_token, worker_token = secrets.token_hex(16), secrets.token_hex(16)
    env = dict(os.environ, CLPSWEEP_CLIENT_TOKEN=client_token, CLPSWEEP_WORKER_TOKEN=worker_token)
    server_log, worker_log = tmp / "server.log", tmp / "worker.log"
    processes = []
    try:
        with open(server_log, "wb") as log:
            server = subprocess.Popen(
                [server_bin, "--listen", "127.0.0.1:0", "--db", str(tmp / "sweeps.db"),
                 "--shutdown-grace", "1"],
                stdout=subprocess.PIPE, stderr=log, env=env)
        processes.append(server)
        ready, _, _ = select.select([server.stdout], [], [], 15)
        line = server.stdout.readline().decode() if ready else ""
        if not line.startswith("listening "):
            pytest.fail(f"the server did not start (got {line!r}):\n{_log(server_log)}",
                        pytrace=False)
        address = f"127.0.0.1:{int(line.split()[1])}"
        with open(worker_log, "wb") as log:
            worker = subprocess.Popen(
                [worker_bin, "--coordinator", address, "--threads", "1", "--grace", "1"],
                stdout=log, stderr=subprocess.STDOUT, env=env)
        processes.append(worker)
        yield {"address": address, "client_token": client_token, "worker_token": worker_token,
               "server_log": server_log, "worker_log": worker_log}
    finally:
        for p in reversed(processes):
            _stop(p)
        if processes:
            processes[0].stdout.close()


@pytest.fixture(scope="module")
def client(cluster):
    with Client(cluster["address"], token=cluster["client_token"], timeout=20) as c:
        yield c


@pytest.fixture(scope="module")
def tiny(client, cluster):
    """The tiny sweep, submitted and finished: (id, final status, progress seen)."""
    seen = []
    sweep_id = client.submit(TINY)
    try:
        final = client.wait(sweep_id, timeout=60, progress=seen.append)
    except ClpsweepError:
        print(_log(cluster["server_log"]), _log(cluster["worker_log"]))
        raise
    return sweep_id, final, seen


# ---------------------------------------------------------------- a sweep end to end

def test_wait_returns_the_final_status(tiny):
    sweep_id, final, seen = tiny
    assert isinstance(sweep_id, int) and sweep_id >= 1
    assert final["state"] == "DONE"
    assert final["sweep_id"] == sweep_id
    assert final["name"] == "py-tiny"
    assert final["points_total"] == 10
    assert final["points_done"] == 10
    assert final["points_failed"] == 0
    assert final["points_cached"] == 0
    assert final["jobs_done"] == final["jobs_total"] >= 1
    assert seen and seen[-1] == final
    assert all(s["points_done"] <= 10 for s in seen)


def test_status(client, tiny):
    sweep_id, final, _ = tiny
    s = client.status(sweep_id)
    assert s["state"] == "DONE"
    for key in ("points_total", "points_done", "points_failed", "points_cached", "jobs_total",
                "jobs_done"):
        assert s[key] == final[key], key
    assert s["created_at"] <= s["updated_at"] <= time.time() + 60
    assert any(x["sweep_id"] == sweep_id for x in client.sweeps())
    assert client.spec(sweep_id).cycles == 10


def test_surface_one_axis(client, tiny):
    sweep_id, _, _ = tiny
    surface = client.surface(sweep_id, "dim_c", x="r")
    assert surface.metric == "dim_c" and surface.x_axis == "r"
    assert len(surface) == 2
    assert sorted(s.labels["robot"] for s in surface) == ["3", "4"]
    for s in surface:
        np.testing.assert_allclose(s.x, [0.5, 1.0, 1.5, 2.0, 2.5])
        assert s.y is None
        assert s.values.shape == (5,) and s.done.shape == (5,)
        assert s.done.dtype == bool and s.done.all()
        assert np.isfinite(s.values).all()
        assert ((s.values > 0.5) & (s.values < 2.5)).all()  # a curve in the plane
    assert surface.find(robot=3).labels == {"robot": "3"}


def test_surface_two_axes_and_filters(client, tiny):
    sweep_id, _, _ = tiny
    sheet = client.surface(sweep_id, "dim_c", x="r", y="robot", joint=2)
    (s,) = sheet.series
    assert s.y is not None and len(s.y) == 2
    assert s.values.shape == (2, 5) and s.done.all() and np.isfinite(s.values).all()

    spectra = client.surface(sweep_id, "spectrum", x="r", y="w_over_w0", where={"robot": 3})
    (s,) = spectra.series
    assert s.x.shape == (5,) and s.y.ndim == 1 and len(s.y) > 10
    assert s.values.shape == (len(s.y), 5)
    assert s.done.all() and np.isfinite(s.values).all() and (s.values >= 0).all()
    assert s.y[0] == 0.0 and s.y[-1] == pytest.approx(10.0, rel=1e-3)

    one = client.surface(sweep_id, "dim_l", x="r", where={"robot": 4, "rho": 0.1})
    assert len(one) == 1 and one.series[0].values.shape == (5,)


def test_extend_at_places_adds_each_point_once(client, tiny):
    # A sweep of its own (the tiny one's points, from the cache), so that the
    # tiny sweep's counts stay as the other tests read them.
    sweep_id = client.submit(dict(TINY, name="py-extend"))
    final = client.wait(sweep_id, timeout=60)
    status, added = client.extend(sweep_id, at=[{"r": 1.25, "rho": 0.1}], robots=[0])
    assert added == 1 and status["points_total"] == final["points_total"] + 1
    done = client.wait(sweep_id, timeout=60)
    assert done["state"] == "DONE" and done["points_done"] == done["points_total"]
    _, again = client.extend(sweep_id, at=[{"r": 1.25, "rho": 0.1}], robots=[0])
    assert again == 0  # a resumed map adds nothing twice
    (s,) = client.surface(sweep_id, "dim_c", x="r", where={"robot": 3}).series
    assert s.present is not None and s.present.all()
    assert 1.25 in s.x.tolist()
    with pytest.raises(ValueError):
        client.extend(sweep_id, r=[1.3], at=[{"r": 1.3}])
    with pytest.raises(ValueError):
        client.extend(sweep_id, at=[{"q": 1.0}])
    with pytest.raises(ClpsweepError) as e:
        client.extend(sweep_id, at=[{"r": 2.95, "rho": 0.1}])
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT


def test_a_sweep_over_dls_lambda_and_its_places(client):
    # A DLS 3R arm over (r, dls_lambda): each point carries its lambda, a
    # surface is over both, and a place at a new lambda adds one DLS point.
    sweep_id = client.submit({"name": "py-dls", "robots": [3], "resolvers": ["CLP", "DLS"],
                              "r": [0.5, 1.5], "rho": 0.1, "dls_lambda": [0.01, 0.3],
                              "cycles": 10, "transient_cycles": 1})
    final = client.wait(sweep_id, timeout=60)
    assert final["state"] == "DONE" and final["points_total"] == 2 + 2 * 2
    points = client.export(sweep_id)
    assert [p["dls_lambda"] for p in points] == [None, None, 0.01, 0.01, 0.3, 0.3]
    assert all(p["link_scale"] == 1.0 and p["gp_gain"] is None for p in points)
    (s,) = client.surface(sweep_id, "dim_l", x="r", y="dls_lambda").series
    assert s.x.tolist() == [0.5, 1.5] and s.y.tolist() == [0.01, 0.3]
    _, added = client.extend(sweep_id, at=[{"r": 1.0, "dls_lambda": 0.1}])
    assert added == 1  # the DLS resolver's alone
    done = client.wait(sweep_id, timeout=60)
    assert done["points_done"] == done["points_total"] == 7
    assert client.export(sweep_id)[-1]["dls_lambda"] == 0.1
    with pytest.raises(ValueError):
        client.extend(sweep_id, at=[{"lambda": 0.1}])
    with pytest.raises(ClpsweepError) as e:
        client.extend(sweep_id, at=[{"r": 1.0, "gp_gain": 0.1}])
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "no resolver of the sweep is gp" in e.value.message


def test_point_and_export(client, tiny):
    sweep_id, _, _ = tiny
    p = client.point(sweep_id, 6)  # robot 4, r = 1.0 (w0 fastest; one rho, one w0)
    assert p["index"] == 6 and p["robot"] == 4 and p["r"] == 1.0 and p["resolver"] == "clp"
    assert p["status"] == "OK" and len(p["key"]) == 64
    assert len(p["joints"]) == 4 and p["q0"].shape == (4,)
    spectrum = p["joints"][0]["spectrum"]
    assert spectrum["ratio"].shape == spectrum["magnitude"].shape
    assert p["joints"][0]["phase_plane"] is None  # not asked for
    # The transient (one fixed cycle: no per-cycle step, so nothing settled)
    # and the uncertainties.
    assert p["transient_cycles"] == 1 and p["regime"] == "UNSETTLED" and not p["settled"]
    assert p["settle_step"] is None and p["settle_steps"].shape == (0,)
    assert p["dim_l_blocks"].shape == (10,)
    assert p["dim_l_min"] == p["dim_l_blocks"].min() and p["dim_l_max"] == p["dim_l_blocks"].max()
    assert p["dim_l_std"] == pytest.approx(p["dim_l_blocks"].std(ddof=1), rel=1e-12)
    assert all(j["dim_c_stderr"] > 0 for j in p["joints"])
    assert p["lyapunov"] is None  # not asked for

    points = client.export(sweep_id)
    assert [q["index"] for q in points] == list(range(10))
    assert all(q["status"] == "OK" for q in points)
    assert points[6]["key"] == p["key"]
    # The export agrees with the surface, bit for bit.
    surface = client.surface(sweep_id, "dim_c", x="r")
    for robot, first in ((3, 0), (4, 5)):
        exported = [q["joints"][0]["dim_c"] for q in points[first:first + 5]]
        np.testing.assert_array_equal(surface.find(robot=robot).values, exported)


def test_lyapunov_spectrum(client):
    sweep_id = client.submit(dict(TINY, name="py-lyapunov", robots=[3], r=[1.2],
                                  analyses=["LYAPUNOV"],
                                  options={"lyapunov_points": 20}))
    assert client.wait(sweep_id, timeout=60)["state"] == "DONE"
    p = client.point(sweep_id, 0)
    l = p["lyapunov"]
    assert l["per_step"].shape == (3,) and l["block_std_per_second"].shape == (3,)
    np.testing.assert_array_equal(l["per_second"], l["per_step"] / 0.001)
    assert l["steps_per_cycle"] == pytest.approx(2 * np.pi / (3.0 * 0.001), rel=1e-15)
    assert l["convergence_per_second"].shape == (20, 3)
    # The curve ends at the result; the task-space directions contract.
    np.testing.assert_array_equal(l["convergence_per_second"][-1], l["per_second"])
    assert l["per_step"].min() < -3
    assert 0 <= l["kaplan_yorke"] <= 3
    surface = client.surface(sweep_id, "lyap_max", x="r")
    assert surface.series[0].values[0] == l["per_second"].max()
    exported = client.export(sweep_id)[0]["lyapunov"]
    np.testing.assert_array_equal(exported["per_step"], l["per_step"])


def test_results_as_pandas_dataframes(client, tiny):
    sweep_id, _, _ = tiny
    # One robot ("4R" is the arm of 4 joints): no axis left to label it by.
    surface = client.surface(sweep_id, "dim_c", x="r", where={"robot": "4R"})
    frame = surface.to_dataframe()
    assert list(frame.columns) == ["r", "dim_c", "done"]
    assert len(frame) == 5 and frame["done"].all()
    np.testing.assert_array_equal(frame["dim_c"].to_numpy(), surface.series[0].values)
    both = client.surface(sweep_id, "dim_c", x="r").to_dataframe()
    assert list(both.columns) == ["robot", "r", "dim_c", "done"]
    np.testing.assert_array_equal(both.loc[both["robot"] == "4", "dim_c"].to_numpy(),
                                  surface.series[0].values)
    points = client.export_dataframe(sweep_id)
    assert len(points) == 10 and list(points["index"]) == list(range(10))
    assert (points["status"] == "OK").all()
    # One column a joint, from 1; the 3R arm has no fourth joint.
    assert {"dim_c_1", "dim_c_4", "drift_3", "dc_2", "dim_l", "regime"} <= set(points.columns)
    assert points.loc[points["robot"] == 3, "dim_c_4"].isna().all()
    np.testing.assert_array_equal(points.loc[points["robot"] == 4, "dim_c_1"].to_numpy(),
                                  client.surface(sweep_id, "dim_c", x="r",
                                                 where={"robot": 4}).series[0].values)
    sheet = client.surface(sweep_id, "dim_c", x="r", y="robot").to_dataframe()
    assert list(sheet.columns) == ["r", "robot", "dim_c", "done"] and len(sheet) == 10


def test_status_counts_every_point_status(client, tiny):
    sweep_id, _, _ = tiny
    s = client.status(sweep_id)
    assert (s["points_ok"], s["points_singular"], s["points_diverged"], s["points_failed"]) == \
        (10, 0, 0, 0)


def test_unreachable_points_are_counted_and_exported_as_holes(client):
    # r = 2.95 is out of a 3R arm's reach at rho = 0.1 (l_T = 3 m).
    sweep_id = client.submit({"name": "py-holes", "robots": [3], "r": [1.0, 2.95], "rho": 0.1,
                              "cycles": 10, "transient": "fixed", "transient_cycles": 2,
                              "unreachable": "skip"})
    s = client.wait(sweep_id, timeout=60)
    assert s["state"] == "DONE"
    assert (s["points_ok"], s["points_unreachable"], s["points_failed"]) == (1, 1, 0)
    points = client.export(sweep_id)
    assert [p["status"] for p in points] == ["OK", "UNREACHABLE"]
    assert "exceeds the workspace radius" in points[1]["error"]


def test_a_second_submission_is_served_from_the_cache(client, tiny):
    sweep_id = client.submit(dict(TINY, name="py-tiny-again"))
    final = client.wait(sweep_id, timeout=30)
    assert final["state"] == "DONE"
    assert final["points_cached"] == final["points_done"] == 10


def test_submit_a_file_and_cancel(client, tmp_path):
    path = tmp_path / "sweep.json"
    path.write_text("""{
      // comments are allowed, as in the C++ client
      "name": "py-cancel", "robots": [{"joints": 3}],
      "resolvers": ["clp", {"kind": "RESOLVER_DLS", "dls_lambda": 0.02}],
      "r": {"start": 0.7, "stop": 2.2, "count": 16}, /* 32 points */ "rho": 0.15,
      "cycles": 200, "points_per_job": 1
    }""")
    sweep_id = client.submit(path)
    cancelled = client.cancel(sweep_id)
    assert cancelled["state"] == "CANCELLED"
    assert client.wait(sweep_id, timeout=10)["state"] == "CANCELLED"
    assert client.status(sweep_id)["points_total"] == 32


def test_wait_times_out(client):
    sweep_id = client.submit(dict(TINY, name="py-slow", r=[1.1, 1.2, 1.3], cycles=2000))
    try:
        with pytest.raises(SweepTimeout) as e:
            client.wait(sweep_id, timeout=0.3)
        assert e.value.code == grpc.StatusCode.DEADLINE_EXCEEDED
        assert isinstance(e.value, TimeoutError)
    finally:
        client.cancel(sweep_id)


# ---------------------------------------------------------------- errors

def test_bad_token_is_unauthenticated(cluster):
    with Client(cluster["address"], token="not-the-right-token-at-all") as c:
        with pytest.raises(ClpsweepError) as e:
            c.status(1)
    assert e.value.code == grpc.StatusCode.UNAUTHENTICATED
    assert e.value.code_name == "UNAUTHENTICATED"
    assert str(e.value).startswith("UNAUTHENTICATED: ")


def test_worker_token_is_permission_denied(cluster):
    with Client(cluster["address"], token=cluster["worker_token"]) as c:
        with pytest.raises(ClpsweepError) as e:
            c.submit(TINY)
    assert e.value.code == grpc.StatusCode.PERMISSION_DENIED


def test_unknown_sweep_is_not_found(client):
    for call in (client.status, client.cancel, lambda i: client.wait(i, timeout=5),
                 lambda i: client.surface(i, "dim_c", x="r"), lambda i: client.point(i, 0),
                 client.export):
        with pytest.raises(ClpsweepError) as e:
            call(987654)
        assert e.value.code == grpc.StatusCode.NOT_FOUND, call


def test_unknown_point_is_not_found(client, tiny):
    with pytest.raises(ClpsweepError) as e:
        client.point(tiny[0], 10)
    assert e.value.code == grpc.StatusCode.NOT_FOUND


def test_bad_spec_key_is_a_value_error_before_sending(client):
    with pytest.raises(ValueError, match=r'cylces: unknown key \(did you mean "cycles"\?\)'):
        client.submit(dict(TINY, cylces=20))


def test_unreachable_point_is_invalid_argument(client):
    with pytest.raises(ClpsweepError) as e:
        client.submit({"robots": [3], "r": [1.0, 5.0], "rho": 0.1})
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "unreachable" in e.value.message


def test_bad_surface_request_is_invalid_argument(client, tiny):
    with pytest.raises(ClpsweepError) as e:
        client.surface(tiny[0], "dim_q", x="r")
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "unknown metric" in e.value.message


def test_no_server_is_unavailable():
    with socket.socket() as s:  # a port that nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with Client(f"127.0.0.1:{port}", token="a" * 32, timeout=5) as c:
        with pytest.raises(ClpsweepError) as e:
            c.status(1)
    assert e.value.code == grpc.StatusCode.UNAVAILABLE
    assert f"127.0.0.1:{port} unreachable" in e.value.message


def test_tokens(monkeypatch, tmp_path):
    monkeypatch.delenv("CLPSWEEP_CLIENT_TOKEN", raising=False)
    with pytest.raises(ValueError, match="no client token"):
        Client("127.0.0.1:1")
    with pytest.raises(ValueError, match="shorter than 16"):
        Client("127.0.0.1:1", token="short")
    with pytest.raises(ValueError, match="whitespace"):
        Client("127.0.0.1:1", token="has a space in the middle")
    with pytest.raises(FileNotFoundError):
        Client("127.0.0.1:1", token_file=tmp_path / "missing.token")
    (tmp_path / "t").write_text("b" * 20 + "\n")
    Client("127.0.0.1:1", token_file=tmp_path / "t").close()
    monkeypatch.setenv("CLPSWEEP_CLIENT_TOKEN", "c" * 20)
    Client("127.0.0.1:1").close()


# ---------------------------------------------------------------- the sweep format

def test_spec_forms():
    spec = clpsweep.spec_from_dict({
        "name": "forms",
        "robots": [3, {"joints": 4}, {"links": [1.5, 1.0, 0.5], "masses": [1, 1, 1]}, 5.0],
        "resolvers": ["CLP", "olp", {"kind": "DLS", "dls_lambda": 0.02},
                      {"kind": "RESOLVER_GP", "gp_gain": 0.2}],
        "r": {"start": 0.5, "stop": 2.5, "step": 0.5},
        "rho": [0.1, 0.2],
        "w0": {"start": 1, "stop": 3, "count": 3},
        "dt": 0.002,
        "cycles": 5e2,
        "transient_cycles": 3,
        "analyses": ["dimensions", "ANALYSIS_SPECTRUM", "Noise"],
        "options": {"channel": "Y", "seed": 2**64 - 1, "sigma": 0.002, "j_max": 9},
        "q0": [0.1, 0.2, 0.3],
        "points_per_job": 4,
    })
    assert [r.joints for r in spec.robots] == [3, 4, 0, 5]
    assert list(spec.robots[2].links) == [1.5, 1.0, 0.5]
    assert [r.kind for r in spec.resolvers] == [pb2.RESOLVER_CLP, pb2.RESOLVER_OLP,
                                                pb2.RESOLVER_DLS, pb2.RESOLVER_GP]
    assert spec.resolvers[2].dls_lambda == 0.02 and not spec.resolvers[2].HasField("gp_gain")
    assert (spec.r.start, spec.r.stop, spec.r.step) == (0.5, 2.5, 0.5)
    assert not spec.r.HasField("count")
    assert list(spec.rho.values) == [0.1, 0.2]
    assert spec.w0.count == 3 and not spec.w0.HasField("step")
    assert spec.cycles == 500 and spec.transient_cycles == 3 and spec.dt == 0.002
    assert list(spec.analyses) == [pb2.ANALYSIS_DIMENSIONS, pb2.ANALYSIS_SPECTRUM,
                                   pb2.ANALYSIS_NOISE]
    assert spec.options.channel == pb2.CHANNEL_Y and spec.options.seed == 2**64 - 1
    assert spec.options.HasField("j_max") and not spec.options.HasField("j_min")
    assert list(spec.q0) == [0.1, 0.2, 0.3] and spec.points_per_job == 4

    minimal = clpsweep.spec_from_dict({"robots": [3], "r": 1.0, "rho": 0.1})
    assert list(minimal.r.values) == [1.0] and not minimal.HasField("options")
    assert not minimal.HasField("cycles") and len(minimal.resolvers) == 0


@pytest.mark.parametrize("bad, message", [
    ({"robots": [3], "r": 1, "rho": 0.1, "seed": 1}, 'seed: unknown key (it belongs in "options")'),
    ({"robots": [3], "r": 1, "rho": 0.1, "colour": 1}, "colour: unknown key (known keys: "),
    ({"robots": [3], "r": {"start": 1, "stpe": 1}, "rho": 0.1},
     'r.stpe: unknown key (did you mean "step"?)'),
    ({"robots": [3], "r": {"values": [1], "start": 1}, "rho": 0.1}, 'r: give either "values"'),
    ({"robots": [3], "r": {"start": 1, "stop": 2}, "rho": 0.1}, 'r: a range needs "step" or'),
    ({"robots": ["4R"], "r": 1, "rho": 0.1}, 'robots[0]: expected a robot'),
    ({"robots": [{"joint": 3}], "r": 1, "rho": 0.1}, 'robots[0].joint: unknown key'),
    ({"robots": [3], "r": 1, "rho": 0.1, "cycles": 2.5}, "cycles: expected an integer, got"),
    ({"robots": [3], "r": 1, "rho": 0.1, "cycles": True}, "cycles: expected an integer, got boolean"),
    ({"robots": [3], "r": "1", "rho": 0.1}, "r: expected an axis"),
    ({"robots": [3], "r": 1}, "rho: missing"),
    ({"robots": [3], "r": 1, "rho": 0.1, "resolver": "CPL"}, 'unknown resolver "CPL" (did you mean "CLP"?'),
    ({"robots": [3], "r": 1, "rho": 0.1, "resolver": "CLP", "resolvers": ["OLP"]}, "not both"),
    ({"robots": [3], "r": 1, "rho": 0.1, "resolver": {"kind": "CLP", "gp_gain": 1}},
     "resolver.gp_gain: only a GP resolver takes gp_gain"),
    ({"robots": [3], "r": 1, "rho": 0.1, "analyses": ["SPECTRUM", "spectrum"]},
     "analyses[1]: SPECTRUM is listed twice"),
    ({"robots": [3], "r": 1, "rho": 0.1, "options": {"seed": -1}},
     "options.seed: expected a non-negative integer, got number -1"),
    ({"robots": [3], "r": 1, "rho": 0.1, "options": {"cycles": 3}},
     'options.cycles: unknown key (it belongs at the top level, not in "options")'),
    ({"robots": [3], "r": 1, "rho": 0.1, "cycles": 3_000_000_000}, "is out of range"),
    ([3], "top level: expected an object of sweep keys, got array"),
])
def test_spec_refusals(bad, message):
    with pytest.raises(ValueError) as e:
        clpsweep.spec_from_dict(bad)
    assert message in str(e.value)


def test_spec_reports_every_problem_at_once():
    with pytest.raises(ValueError) as e:
        clpsweep.spec_from_dict({"robots": [3, "4R"], "r": {"step": "0.5"}, "cylces": 20})
    problems = str(e.value).split("; ")
    assert len(problems) >= 4, problems
    assert problems[0].startswith("robots[1]: ")


def test_spec_files(tmp_path):
    ok = tmp_path / "ok.json"
    ok.write_text('\ufeff{"robots": [3], /* the circle */ "r": 1.0, // m\n "rho": 0.1}')
    assert list(clpsweep.load_spec(ok).rho.values) == [0.1]
    dup = tmp_path / "dup.json"
    dup.write_text('{"robots": [3], "r": 1, "rho": 0.1, "rho": 0.2}')
    with pytest.raises(ValueError, match="dup.json: rho: duplicate key"):
        clpsweep.load_spec(dup)
    nan = tmp_path / "nan.json"
    nan.write_text('{"robots": [3], "r": NaN, "rho": 0.1}')
    with pytest.raises(ValueError, match="NaN and Infinity"):
        clpsweep.load_spec(nan)
    broken = tmp_path / "broken.json"
    broken.write_text('{"robots": [3],\n "r" 1}')
    with pytest.raises(ValueError, match="invalid JSON at line 2"):
        clpsweep.load_spec(broken)
    with pytest.raises(TypeError):
        clpsweep.spec.to_spec(42)


def test_spec_examples_of_the_repository():
    examples = os.path.join(os.path.dirname(__file__), "..", "..", "..", "examples")
    names = [n for n in os.listdir(examples) if n.endswith(".json")]
    assert names
    for name in names:
        spec = clpsweep.load_spec(os.path.join(examples, name))
        with open(os.path.join(examples, name)) as f:
            assert spec.name == json.load(f).get("name", "")
