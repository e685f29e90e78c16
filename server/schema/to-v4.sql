-- Version 3 to 4: a point of a sweep that skips unreachable points is kept
-- as a hole: the reason its arm cannot reach the circle, '' for a point
-- that runs. Such a point never has a job nor a results row.
ALTER TABLE sweep_points ADD COLUMN unreachable TEXT NOT NULL DEFAULT '';
UPDATE schema_meta SET value = 4 WHERE key = 'schema_version';
