-- Version 6 to 7: a job's points are named by their own rows rather than a
-- row of job_points each, so that submitting a sweep writes one row per
-- point, not two, and one index entry for it fewer. A point's job is
-- sweep_points.job_id; a job's points are those rows of its sweep from
-- first_idx to last_idx whose job_id is the job's (jobs are made in index
-- order, so the range holds no other job's points, only cached and
-- unreachable ones, which are in none).
ALTER TABLE jobs ADD COLUMN first_idx INTEGER NOT NULL DEFAULT 0;  -- its points' lowest idx
ALTER TABLE jobs ADD COLUMN last_idx INTEGER NOT NULL DEFAULT 0;   -- and highest
ALTER TABLE sweep_points ADD COLUMN job_id INTEGER DEFAULT NULL;   -- jobs.id; NULL: in no job

UPDATE jobs SET
  first_idx = coalesce((SELECT min(jp.idx) FROM job_points jp WHERE jp.job_id = jobs.id), 0),
  last_idx = coalesce((SELECT max(jp.idx) FROM job_points jp WHERE jp.job_id = jobs.id), 0);
UPDATE sweep_points SET job_id = jp.job_id
  FROM job_points jp JOIN jobs j ON j.id = jp.job_id
  WHERE sweep_points.sweep_id = j.sweep_id AND sweep_points.idx = jp.idx;

DROP INDEX job_points_by_idx;
DROP TABLE job_points;

-- Two index entries fewer for each new job: the queries by sweep and state
-- use jobs_by_state (state, sweep_id, id), and lease tokens are indexed
-- only to keep them unique, which a job not yet leased (NULL) needs no
-- entry for.
DROP INDEX jobs_by_sweep;
DROP INDEX jobs_by_lease_token;
CREATE UNIQUE INDEX jobs_by_lease_token ON jobs (lease_token) WHERE lease_token IS NOT NULL;
-- A point's key sought by its first 16 hex digits (64 bits), then
-- compared whole: index entries a quarter the size, which a sweep's keys,
-- being hashes, go into in random order. Queries name the same expression:
-- WHERE substr(point_key, 1, 16) = substr(?1, 1, 16) AND +point_key = ?1
-- (without the +, SQLite puts ?1 into the first term, which then no longer
-- names the index's expression).
DROP INDEX sweep_points_by_key;
CREATE INDEX sweep_points_by_key ON sweep_points (substr(point_key, 1, 16));
UPDATE schema_meta SET value = 7 WHERE key = 'schema_version';
