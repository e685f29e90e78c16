-- Version 5 to 6: what a sweep's status counts, kept with the writes that
-- change it, and what a surface reads its points by, so that neither reads
-- every point of a sweep. Filled here from a full recount of each sweep.

-- A sweep's counts (SCHEMA.md, "Sweep state"), changed in the transaction
-- of every write that changes them. points_done = with_result -
-- failed_open + failed_no_result + unreachable; points_failed = failed -
-- failed_open + failed_no_result.
CREATE TABLE sweep_counts (
  sweep_id         INTEGER PRIMARY KEY REFERENCES sweeps (id),
  points           INTEGER NOT NULL DEFAULT 0,  -- rows of sweep_points
  cached           INTEGER NOT NULL DEFAULT 0,  -- of them, cached = 1
  unreachable      INTEGER NOT NULL DEFAULT 0,  -- of them, unreachable <> ''
  with_result      INTEGER NOT NULL DEFAULT 0,  -- of them, with a results row
  failed           INTEGER NOT NULL DEFAULT 0,  -- ... whose status is FAILED
  singular         INTEGER NOT NULL DEFAULT 0,  -- ... SINGULAR
  diverged         INTEGER NOT NULL DEFAULT 0,  -- ... DIVERGED
  failed_open      INTEGER NOT NULL DEFAULT 0,  -- FAILED, in a QUEUED or LEASED job of the sweep
  failed_no_result INTEGER NOT NULL DEFAULT 0,  -- no result, in a FAILED job of the sweep
  jobs             INTEGER NOT NULL DEFAULT 0,  -- rows of jobs
  jobs_leased      INTEGER NOT NULL DEFAULT 0,  -- of them, LEASED
  jobs_closed      INTEGER NOT NULL DEFAULT 0,  -- DONE or FAILED
  jobs_cancelled   INTEGER NOT NULL DEFAULT 0   -- CANCELLED
);

-- The values a sweep's points take on the axes a surface reads them by:
-- robot (value its index, detail its joints), resolver (value its index,
-- detail its kind), r, rho and w0 (value the float64 coordinate, detail '').
CREATE TABLE sweep_axes (
  sweep_id INTEGER NOT NULL REFERENCES sweeps (id),
  axis     TEXT NOT NULL CHECK (axis IN ('robot', 'resolver', 'r', 'rho', 'w0')),
  value    NOT NULL,
  detail   TEXT NOT NULL,
  PRIMARY KEY (sweep_id, axis, value, detail)
) WITHOUT ROWID;

-- A surface's points, sought by their place; the job holding a point.
CREATE INDEX sweep_points_by_place ON sweep_points (sweep_id, w0, rho, r);
CREATE INDEX job_points_by_idx ON job_points (idx);

INSERT INTO sweep_axes (sweep_id, axis, value, detail)
  SELECT DISTINCT sweep_id, 'robot', robot, CAST(joints AS TEXT) FROM sweep_points;
INSERT INTO sweep_axes (sweep_id, axis, value, detail)
  SELECT DISTINCT sweep_id, 'resolver', resolver, resolver_kind FROM sweep_points;
INSERT OR IGNORE INTO sweep_axes (sweep_id, axis, value, detail)
  SELECT sweep_id, 'r', r, '' FROM sweep_points;
INSERT OR IGNORE INTO sweep_axes (sweep_id, axis, value, detail)
  SELECT sweep_id, 'rho', rho, '' FROM sweep_points;
INSERT OR IGNORE INTO sweep_axes (sweep_id, axis, value, detail)
  SELECT sweep_id, 'w0', w0, '' FROM sweep_points;

INSERT INTO sweep_counts (sweep_id, points, cached, unreachable, with_result, failed, singular,
                          diverged, failed_open, failed_no_result, jobs, jobs_leased, jobs_closed,
                          jobs_cancelled)
  SELECT s.id,
    (SELECT count(*) FROM sweep_points sp WHERE sp.sweep_id = s.id),
    (SELECT coalesce(sum(sp.cached), 0) FROM sweep_points sp WHERE sp.sweep_id = s.id),
    (SELECT coalesce(sum(sp.unreachable <> ''), 0) FROM sweep_points sp WHERE sp.sweep_id = s.id),
    (SELECT count(*) FROM sweep_points sp JOIN results r ON r.point_key = sp.point_key
      WHERE sp.sweep_id = s.id),
    (SELECT count(*) FROM sweep_points sp JOIN results r ON r.point_key = sp.point_key
      WHERE sp.sweep_id = s.id AND r.status = 'FAILED'),
    (SELECT count(*) FROM sweep_points sp JOIN results r ON r.point_key = sp.point_key
      WHERE sp.sweep_id = s.id AND r.status = 'SINGULAR'),
    (SELECT count(*) FROM sweep_points sp JOIN results r ON r.point_key = sp.point_key
      WHERE sp.sweep_id = s.id AND r.status = 'DIVERGED'),
    (SELECT count(*) FROM jobs j JOIN job_points jp ON jp.job_id = j.id
      JOIN sweep_points sp ON sp.sweep_id = j.sweep_id AND sp.idx = jp.idx
      JOIN results r ON r.point_key = sp.point_key
      WHERE j.sweep_id = s.id AND j.state IN ('QUEUED', 'LEASED') AND r.status = 'FAILED'),
    (SELECT count(*) FROM jobs j JOIN job_points jp ON jp.job_id = j.id
      JOIN sweep_points sp ON sp.sweep_id = j.sweep_id AND sp.idx = jp.idx
      LEFT JOIN results r ON r.point_key = sp.point_key
      WHERE j.sweep_id = s.id AND j.state = 'FAILED' AND r.point_key IS NULL),
    (SELECT count(*) FROM jobs j WHERE j.sweep_id = s.id),
    (SELECT count(*) FROM jobs j WHERE j.sweep_id = s.id AND j.state = 'LEASED'),
    (SELECT count(*) FROM jobs j WHERE j.sweep_id = s.id AND j.state IN ('DONE', 'FAILED')),
    (SELECT count(*) FROM jobs j WHERE j.sweep_id = s.id AND j.state = 'CANCELLED')
  FROM sweeps s;
UPDATE schema_meta SET value = 6 WHERE key = 'schema_version';
