"""WAL pages a stored result writes, for the layouts of the result tables:
schema 8's (keyed by the point key), one keyed by a row id, and schema 9's
(keyed by the point id).

    python3 bench/result_layout_pages.py [--results 20000] [--group 36]

The figure is a count, not a time, so a loaded machine does not change it:
results of the ingest bench's shape (a row of scalars and a 3-value q0, and
three joint rows with three 9-value box-count arrays), keyed by SHA-256 hex
like point keys, are inserted `--group` to a transaction into a fresh file in
WAL mode with checkpoints off; the WAL's growth over the results is the
frames (pages) the commits wrote.

- schema8: `results` WITHOUT ROWID keyed by point_key, `result_joints` a row
  id table with its (point_key, joint) key index, as server/schema/v1.sql.
- rowid: `results` keyed by an integer appended in order with a unique index
  on point_key, and `result_joints` WITHOUT ROWID keyed by (result id,
  joint), so only the point_key index takes random inserts.
- schema9: `results` keyed by the point id, given in the order the points
  were written (here the results' order), with point_key unindexed, and
  `result_joints` a row id table with its (point_id, joint) key index, as
  server/schema/to-v9.sql: no random inserts.
"""

import argparse
import hashlib
import os
import sqlite3
import struct
import tempfile


def scalars(n):
    return ", ".join(f"c{i} REAL" for i in range(n))


LAYOUTS = {
    "schema8": [
        f"CREATE TABLE results (point_key TEXT PRIMARY KEY NOT NULL, {scalars(24)}, q0 BLOB)"
        " WITHOUT ROWID",
        "CREATE TABLE result_joints (point_key TEXT NOT NULL REFERENCES results (point_key),"
        f" joint INTEGER, {scalars(12)}, box_j BLOB, box_eps BLOB, box_counts BLOB,"
        " PRIMARY KEY (point_key, joint))",
    ],
    "rowid": [
        "CREATE TABLE results (id INTEGER PRIMARY KEY, point_key TEXT UNIQUE NOT NULL,"
        f" {scalars(24)}, q0 BLOB)",
        "CREATE TABLE result_joints (result_id INTEGER NOT NULL REFERENCES results (id),"
        f" joint INTEGER, {scalars(12)}, box_j BLOB, box_eps BLOB, box_counts BLOB,"
        " PRIMARY KEY (result_id, joint)) WITHOUT ROWID",
    ],
    "schema9": [
        f"CREATE TABLE results (point_id INTEGER PRIMARY KEY, point_key TEXT NOT NULL,"
        f" {scalars(24)}, q0 BLOB)",
        "CREATE TABLE result_joints (point_id INTEGER NOT NULL REFERENCES results (point_id),"
        f" joint INTEGER, {scalars(12)}, box_j BLOB, box_eps BLOB, box_counts BLOB,"
        " PRIMARY KEY (point_id, joint))",
    ],
}

PAGE = 4096
FRAME = PAGE + 24  # a WAL frame: its header and the page
ARRAY = struct.pack("9d", *range(9))


def frames_a_result(layout, path, results, group):
    db = sqlite3.connect(path, isolation_level=None)
    db.execute(f"PRAGMA page_size = {PAGE}")
    db.execute("PRAGMA journal_mode = WAL")
    db.execute("PRAGMA synchronous = FULL")
    db.execute("PRAGMA foreign_keys = ON")
    db.execute("PRAGMA cache_size = -65536")
    db.execute("PRAGMA wal_autocheckpoint = 0")
    for sql in LAYOUTS[layout]:
        db.execute(sql)
    before = os.path.getsize(path + "-wal")
    row = ", ".join("?" * 24)
    joint = ", ".join("?" * 12)
    for start in range(0, results, group):
        db.execute("BEGIN IMMEDIATE")
        for i in range(start, min(results, start + group)):
            key = hashlib.sha256(str(i).encode()).hexdigest()
            values = [float(i)] * 24
            if layout == "schema8":
                db.execute(f"INSERT INTO results VALUES (?, {row}, ?)", [key, *values, ARRAY[:24]])
                parent = key
            elif layout == "schema9":
                db.execute(f"INSERT INTO results VALUES (?, ?, {row}, ?)",
                           [i + 1, key, *values, ARRAY[:24]])
                parent = i + 1
            else:
                parent = db.execute(
                    f"INSERT INTO results VALUES (NULL, ?, {row}, ?) RETURNING id",
                    [key, *values, ARRAY[:24]],
                ).fetchone()[0]
            for j in range(3):
                db.execute(
                    f"INSERT INTO result_joints VALUES (?, ?, {joint}, ?, ?, ?)",
                    [parent, j, *values[:12], ARRAY, ARRAY, ARRAY],
                )
        db.execute("COMMIT")
    frames = (os.path.getsize(path + "-wal") - before) / FRAME
    pages = db.execute("PRAGMA page_count").fetchone()[0]
    db.close()
    return frames / results, pages


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=int, default=20000)
    parser.add_argument("--group", type=int, default=36, help="results a transaction")
    args = parser.parse_args()
    if args.results < 1 or args.group < 1:
        parser.error("--results and --group must be at least 1")
    with tempfile.TemporaryDirectory(prefix="clpsweep_layout_") as folder:
        for layout in LAYOUTS:
            per_result, pages = frames_a_result(
                layout, os.path.join(folder, f"{layout}.db"), args.results, args.group
            )
            print(
                f"{layout}: {args.results} results, {args.group} a commit: "
                f"{per_result:.2f} WAL frames a result, {pages} pages of database"
            )


if __name__ == "__main__":
    main()
