"""examples/read_sqlite.py against a database written by `clpsweep run`."""

import csv
import json
import sqlite3
import struct
import subprocess

import numpy as np
import pytest

import read_sqlite as rs

SPEC = {
    "name": "py-sqlite",
    "robots": [3, 4],
    "r": {"start": 0.5, "stop": 2.5, "step": 0.5},
    "rho": 0.1,
    "cycles": 10,
    "transient_cycles": 1,
}


@pytest.fixture(scope="module")
def run(tmp_path_factory, client_bin):
    """The tiny sweep run locally: (database path, rows of results.csv, tmp dir)."""
    tmp = tmp_path_factory.mktemp("run")
    spec = tmp / "spec.json"
    spec.write_text(json.dumps(SPEC))
    out = tmp / "out"
    done = subprocess.run([client_bin, "run", str(spec), "--out", str(out), "--threads", "1"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return out / "clpsweep.db", rows, tmp


def _number(text):
    return float(text) if text != "" else np.nan


def test_list_sweeps(run):
    db, _, _ = run
    con = rs.connect(db)
    (sweep,) = rs.list_sweeps(con)
    assert sweep["id"] == 1 and sweep["name"] == "py-sqlite"
    assert sweep["points"] == sweep["with_result"] == 10 and sweep["failed"] == 0
    assert not sweep["cancelled"]
    assert rs.robots(con, 1) == [(0, 3), (1, 4)]


def test_dim_c_against_r_matches_results_csv(run):
    db, rows, _ = run
    surfaces = rs.dim_c_against_r(rs.connect(db), 1)
    assert sorted(surfaces) == [0, 1]
    for robot_index, joints in ((0, 3), (1, 4)):
        d = surfaces[robot_index]
        assert d["joints"] == joints
        np.testing.assert_array_equal(d["r"], [0.5, 1.0, 1.5, 2.0, 2.5])
        assert d["dim_c"].shape == (joints, 5)
        mine = sorted((r for r in rows if int(r["robot"]) == joints), key=lambda r: float(r["r"]))
        assert [float(r["r"]) for r in mine] == list(d["r"])
        # %.17g in the CSV: the same doubles, bit for bit.
        expected = np.array([[_number(r[f"dim_c_{j + 1}"]) for r in mine] for j in range(joints)])
        np.testing.assert_array_equal(d["dim_c"], expected)
        assert np.isfinite(d["dim_c"]).all()


def test_spectrum_blob_matches_simulate(run, client_bin):
    db, rows, tmp = run
    con = rs.connect(db)
    ratio, magnitude = rs.spectrum(con, 1, index=0, joint=0)
    assert ratio.dtype == np.float64 and ratio.shape == magnitude.shape and len(ratio) > 10
    assert ratio[0] == 0.0 and np.all(np.diff(ratio) > 0)
    # The DC bin is |mean qd_1|, which results.csv has as dc_1 (from the direct mean).
    row0 = next(r for r in rows if r["index"] == "0")
    assert magnitude[0] == pytest.approx(float(row0["dc_1"]), rel=1e-9)
    # Point 0 again, alone: the engine is deterministic, so the same bits.
    spectrum_csv = tmp / "spectrum.csv"
    subprocess.run([client_bin, "simulate", "--robot", "3", "--r", "0.5", "--rho", "0.1",
                    "--cycles", "10", "--transient", "1", "--spectrum-csv", str(spectrum_csv)],
                   check=True, capture_output=True, timeout=60)
    table = np.loadtxt(spectrum_csv, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(ratio, table[:, 0])
    np.testing.assert_array_equal(magnitude, table[:, 1])


def test_blob_decoding():
    values = [0.0, -0.0, 1.5, float("nan"), -1e300]
    blob = struct.pack("<5d", *values)
    decoded = rs.f64(blob)
    assert decoded.tobytes() == blob and decoded[2] == 1.5 and np.isnan(decoded[3])
    assert np.signbit(decoded[1])
    assert rs.i64((-3).to_bytes(8, "little", signed=True)).tolist() == [-3]
    assert rs.f64(b"").shape == (0,) and rs.f64(None) is None


def test_script(run, capsys):
    db, _, _ = run
    assert rs.main([str(db)]) == 0
    out = capsys.readouterr().out
    assert "py-sqlite" in out and "robot #1 (4R)" in out and "joint 4" in out
    assert "spectrum of point 0, joint 1" in out


def test_refuses_other_files(tmp_path):
    other = tmp_path / "other.db"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE t(x)")
    con.commit()
    con.close()
    with pytest.raises(ValueError, match="not a clpsweep database"):
        rs.connect(other)


def test_regimes_of_a_fixed_transient(run):
    db, rows, _ = run
    got = rs.regimes(rs.connect(db), 1)
    assert [g[0] for g in got] == list(range(10))
    # One fixed cycle sees no per-cycle step, so it can tell nothing: UNSETTLED.
    assert {g[3] for g in got} == {"UNSETTLED"}
    assert {g[4] for g in got} == {1}
    by_index = {int(r["index"]): r for r in rows}
    for idx, _, r, regime, cycles in got:
        assert by_index[idx]["regime"] == regime and float(by_index[idx]["r"]) == r
