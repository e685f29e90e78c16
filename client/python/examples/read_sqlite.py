#!/usr/bin/python3
"""Reads a clpsweep SQLite file directly, with the schema of server/SCHEMA.md.

Needs only the standard library's sqlite3 and NumPy (no gRPC, no generated
code). The file is opened read-only; the coordinator may be running.

    read_sqlite.py DB             # the sweeps, then dim_C against r for the newest
    read_sqlite.py DB SWEEP_ID    # dim_C per joint against r for each robot of SWEEP_ID

As a module:

    import read_sqlite as rs
    con = rs.connect("out/small/clpsweep.db")
    rs.list_sweeps(con)                    # [{"id", "name", "created_at", "points", ...}]
    rs.dim_c_against_r(con, 1)             # {joints: {"r": array, "dim_c": array (k, len(r))}}
    rs.spectrum(con, 1, index=0, joint=0)  # (w/w0 array, |X| array) from the BLOBs
"""

import argparse
import sqlite3
import sys
import urllib.parse

try:
    import numpy as np
except ImportError as e:
    sys.exit(f"read_sqlite.py: it needs NumPy: apt-get install python3-numpy ({e})")

# Version 2 adds columns (the transient and the uncertainties) and removes
# none, version 3 adds a table (result_lyapunov), version 4 a column
# (sweep_points.unreachable: holes, which have no results row and so are
# left out here as any point without an OK result is) and version 5 columns
# of sweep_points (the optional axes), version 6 tables this reader does
# not read (sweep_counts, sweep_axes), and version 7 changes only what names
# a job's points (jobs.first_idx, last_idx and sweep_points.job_id instead of
# job_points) and indexes, which this reader does not read either, and
# version 8 a column (sweeps.points_to_write: the points of a large sweep
# still to be written, which have no rows yet), so its queries hold for all
# eight. Version 9 keys the result tables by a point id (sweep_points.point_id,
# results.point_id, result_joints.point_id) instead of the point key, which
# is how a point finds its result from then on (`_keyed`).
SCHEMA_VERSIONS = (1, 2, 3, 4, 5, 6, 7, 8, 9)


def _version(con):
    return con.execute("SELECT value FROM schema_meta WHERE key = 'schema_version'").fetchone()[0]


def _keyed(con):
    """The column a result's rows are keyed by in the file's schema, in
    sweep_points and in results and result_joints alike."""
    return "point_id" if _version(con) >= 9 else "point_key"


def connect(path):
    """A read-only connection to the file; ValueError for a schema version it does not know."""
    uri = "file:" + urllib.parse.quote(str(path)) + "?mode=ro"
    con = sqlite3.connect(uri, uri=True)
    try:
        row = con.execute("SELECT value FROM schema_meta WHERE key = 'schema_version'").fetchone()
    except sqlite3.DatabaseError as e:
        con.close()
        raise ValueError(f"{path} is not a clpsweep database: {e}") from None
    if row is None or row[0] not in SCHEMA_VERSIONS:
        con.close()
        raise ValueError(f"{path}: schema version {row and row[0]}, this reader knows "
                         f"{', '.join(map(str, SCHEMA_VERSIONS))}")
    return con


def f64(blob):
    """A packed little-endian float64 BLOB as a NumPy array (None stays None)."""
    return None if blob is None else np.frombuffer(blob, dtype="<f8")


def i64(blob):
    """A packed little-endian int64 BLOB as a NumPy array (None stays None)."""
    return None if blob is None else np.frombuffer(blob, dtype="<i8")


def list_sweeps(con):
    """Every sweep, newest first, with its point counts."""
    rows = con.execute("""
        SELECT s.id, s.name, s.created_at, s.cancelled,
               COUNT(sp.idx),
               COUNT(r.status),
               SUM(CASE WHEN r.status = 'FAILED' THEN 1 ELSE 0 END)
        FROM sweeps s
        LEFT JOIN sweep_points sp ON sp.sweep_id = s.id
        LEFT JOIN results r ON r.{key} = sp.{key}
        GROUP BY s.id ORDER BY s.id DESC""".format(key=_keyed(con))).fetchall()
    return [{"id": i, "name": name, "created_at": created, "cancelled": bool(cancelled),
             "points": points, "with_result": with_result, "failed": failed or 0}
            for i, name, created, cancelled, points, with_result, failed in rows]


def robots(con, sweep_id):
    """The robots of a sweep: [(robot index into the spec, joints)], in spec order."""
    return con.execute("""
        SELECT DISTINCT robot, joints FROM sweep_points WHERE sweep_id = ?
        ORDER BY robot""", (sweep_id,)).fetchall()


def dim_c_against_r(con, sweep_id, rho=None, w0=None, resolver=None):
    """dim_C of every joint against r, for each robot of the sweep.

    Returns {robot index: {"joints": k, "r": (n,) array, "dim_c": (k, n) array}},
    with NaN where a point has no result yet, is not OK, or has no dim_C. The
    sweep must have one rho, w0 and resolver, or the filters must pick one.
    """
    where, args = ["sp.sweep_id = ?"], [sweep_id]
    for column, value in (("sp.rho", rho), ("sp.w0", w0), ("sp.resolver", resolver)):
        if value is not None:
            where.append(f"{column} = ?")
            args.append(value)
    key = _keyed(con)
    rows = con.execute(f"""
        SELECT sp.robot, sp.joints, sp.r, sp.rho, sp.w0, sp.resolver, r.status, j.joint, j.dim_c
        FROM sweep_points sp
        LEFT JOIN results r ON r.{key} = sp.{key}
        LEFT JOIN result_joints j ON j.{key} = sp.{key}
        WHERE {' AND '.join(where)}
        ORDER BY sp.robot, sp.r, j.joint""", args).fetchall()
    others = {(rho_, w0_, res) for _, _, _, rho_, w0_, res, _, _, _ in rows}
    if len(others) > 1:
        raise ValueError(f"sweep {sweep_id} has {len(others)} combinations of rho, w0 and "
                         "resolver: pick one with rho=, w0=, resolver=")
    out = {}
    for robot, joints in {(row[0], row[1]) for row in rows}:
        mine = [row for row in rows if row[0] == robot]
        r = np.array(sorted({row[2] for row in mine}), dtype=np.float64)
        dim_c = np.full((joints, len(r)), np.nan)
        for _, _, r_, _, _, _, status, joint, value in mine:
            if status == "OK" and joint is not None and value is not None:
                dim_c[joint, np.searchsorted(r, r_)] = value
        out[robot] = {"joints": joints, "r": r, "dim_c": dim_c}
    return dict(sorted(out.items()))


def regimes(con, sweep_id):
    """The regime of each point with a result: [(index, robot index, r, regime,
    transient cycles)] in index order; the regime is None for a point that is
    not OK, and for files of schema version 1, which did not record it."""
    recorded = _version(con) >= 2
    key = _keyed(con)
    rows = con.execute(f"""
        SELECT sp.idx, sp.robot, sp.r, r.status,
               {'r.regime, r.transient_cycles' if recorded else 'NULL, NULL'}
        FROM sweep_points sp JOIN results r ON r.{key} = sp.{key}
        WHERE sp.sweep_id = ? ORDER BY sp.idx""", (sweep_id,)).fetchall()
    return [(idx, robot, r, regime if status == "OK" else None, cycles)
            for idx, robot, r, status, regime, cycles in rows]


def result_key(con, sweep_id, index):
    """What the point's result rows are keyed by: its point id (schema 9 on),
    else its point key."""
    row = con.execute(f"SELECT {_keyed(con)} FROM sweep_points WHERE sweep_id = ? AND idx = ?",
                      (sweep_id, index)).fetchone()
    if row is None:
        raise KeyError(f"sweep {sweep_id} has no point {index}")
    return row[0]


def spectrum(con, sweep_id, index=0, joint=0):
    """The spectrum of one joint (0-based) of one point: (w/w0, |X|) arrays,
    decoded from the little-endian float64 BLOBs; None if it has none."""
    key = result_key(con, sweep_id, index)
    row = con.execute(f"""
        SELECT spectrum_ratio, spectrum_magnitude FROM result_joints
        WHERE {_keyed(con)} = ? AND joint = ? AND has_spectrum = 1""", (key, joint)).fetchone()
    if row is None:
        return None
    return f64(row[0]), f64(row[1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("db", help="the clpsweep SQLite file")
    parser.add_argument("sweep_id", nargs="?", type=int, help="default: the newest sweep")
    args = parser.parse_args(argv)
    np.set_printoptions(precision=4, suppress=True, linewidth=120)
    con = connect(args.db)
    sweeps = list_sweeps(con)
    print("sweeps:")
    for s in sweeps:
        print(f"  {s['id']:4d}  {s['name'] or '-':20s} {s['with_result']}/{s['points']} points "
              f"with a result, {s['failed']} failed{' (cancelled)' if s['cancelled'] else ''}")
    if not sweeps:
        return 0
    sweep_id = args.sweep_id if args.sweep_id is not None else sweeps[0]["id"]
    print(f"\nsweep {sweep_id}: dim_C per joint against r")
    for robot, d in dim_c_against_r(con, sweep_id).items():
        print(f"  robot #{robot} ({d['joints']}R)")
        print(f"    r        {d['r']}")
        for j, row in enumerate(d["dim_c"]):
            print(f"    joint {j + 1}  {row}")
    s = spectrum(con, sweep_id, index=0, joint=0)
    if s is not None:
        ratio, magnitude = s
        peak = int(np.argmax(magnitude[1:])) + 1 if len(magnitude) > 1 else 0
        print(f"\nspectrum of point 0, joint 1: {len(ratio)} bins up to w/w0 = {ratio[-1]:.3g}; "
              f"|X(0)| = {magnitude[0]:.4g}, largest |X| = {magnitude[peak]:.4g} "
              f"at w/w0 = {ratio[peak]:.4g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
