-- Version 8 to 9: results keyed by a point id rather than by the point key.
--
-- A point key is a hash, so results keyed by it land in random order: each
-- stored result wrote a leaf of its own in results, another in
-- result_joints' key index, and split one every few rows (3.8 WAL pages a
-- result, bench/result_layout_pages.py). A point id is an integer given to
-- a key when a sweep first holds it, in the order sweeps and their points
-- are written; every sweep_points row of the key has the same one. A job's
-- points are a run of a sweep's points, so their results are next to each
-- other in results, result_joints and result_lyapunov, and a completion
-- writes the leaves the job's neighbours share (0.5 pages a result). The
-- key is still each result's (results.point_key), but a result is found
-- through sweep_points, whose key index (sweep_points_by_key) is written
-- when a sweep's points are, not when their results are.
--
-- counters 'point_ids' holds the last id given.
--
-- The tables rebuilt here also lose their CHECKs of a value IN a list of
-- more than two: SQLite builds a table of the list for every row it checks
-- against one (about 3 us a list, as much as the rest of a result's row),
-- and the same test written with = and OR costs next to nothing. So
-- results, jobs (whose state every lease and completion writes) and
-- sweep_points test their words so.

-- Ids in the order the keys first appear (by sweep, then index); a result
-- whose key no sweep holds (none should be) keeps its row with an id after
-- those.
CREATE TABLE point_ids_v9 (id INTEGER PRIMARY KEY, point_key TEXT UNIQUE NOT NULL);
INSERT INTO point_ids_v9 (point_key)
  SELECT point_key FROM sweep_points GROUP BY point_key ORDER BY min(sweep_id * 4294967296 + idx);
INSERT OR IGNORE INTO point_ids_v9 (point_key) SELECT point_key FROM results ORDER BY point_key;
INSERT INTO counters (name, value)
  VALUES ('point_ids', (SELECT coalesce(max(id), 0) FROM point_ids_v9));

CREATE TABLE sweep_points_v9 (
  sweep_id      INTEGER NOT NULL REFERENCES sweeps (id),
  idx           INTEGER NOT NULL,
  robot         INTEGER NOT NULL,
  resolver      INTEGER NOT NULL,
  joints        INTEGER NOT NULL,
  resolver_kind TEXT NOT NULL CHECK (resolver_kind = 'clp' OR resolver_kind = 'olp'
                                     OR resolver_kind = 'dls' OR resolver_kind = 'gp'),
  r             NOT NULL,
  rho           NOT NULL,
  w0            NOT NULL,
  point_key     TEXT NOT NULL,
  cached        INTEGER NOT NULL CHECK (cached IN (0, 1)),
  unreachable   TEXT NOT NULL DEFAULT '',
  link_scale    NOT NULL DEFAULT 1.0,
  dls_lambda    DEFAULT NULL,
  gp_gain       DEFAULT NULL,
  job_id        INTEGER DEFAULT NULL,
  point_id      INTEGER NOT NULL,  -- results.point_id: the same in every row of the key
  PRIMARY KEY (sweep_id, idx)
) WITHOUT ROWID;
INSERT INTO sweep_points_v9
  SELECT sp.sweep_id, sp.idx, sp.robot, sp.resolver, sp.joints, sp.resolver_kind, sp.r, sp.rho,
         sp.w0, sp.point_key, sp.cached, sp.unreachable, sp.link_scale, sp.dls_lambda,
         sp.gp_gain, sp.job_id, m.id
  FROM sweep_points sp JOIN point_ids_v9 m USING (point_key) ORDER BY sp.sweep_id, sp.idx;
DROP INDEX sweep_points_by_place;
DROP INDEX sweep_points_by_key;
DROP TABLE sweep_points;
ALTER TABLE sweep_points_v9 RENAME TO sweep_points;
CREATE INDEX sweep_points_by_place ON sweep_points (sweep_id, w0, rho, r);
CREATE INDEX sweep_points_by_key ON sweep_points (substr(point_key, 1, 16));

CREATE TABLE jobs_v9 (
  id               INTEGER PRIMARY KEY,
  sweep_id         INTEGER NOT NULL REFERENCES sweeps (id),
  state            TEXT NOT NULL
                   CHECK (state = 'QUEUED' OR state = 'LEASED' OR state = 'DONE'
                          OR state = 'FAILED' OR state = 'CANCELLED'),
  attempts         INTEGER NOT NULL DEFAULT 0,
  lease_token      INTEGER,
  worker_id        TEXT,
  lease_expires_at,
  last_error       TEXT NOT NULL DEFAULT '',
  created_at       NOT NULL,
  updated_at       NOT NULL,
  first_idx        INTEGER NOT NULL DEFAULT 0,
  last_idx         INTEGER NOT NULL DEFAULT 0
);
INSERT INTO jobs_v9
  SELECT id, sweep_id, state, attempts, lease_token, worker_id, lease_expires_at, last_error,
         created_at, updated_at, first_idx, last_idx
  FROM jobs ORDER BY id;
DROP INDEX jobs_by_state;
DROP INDEX jobs_by_lease_token;
DROP TABLE jobs;
ALTER TABLE jobs_v9 RENAME TO jobs;
CREATE INDEX jobs_by_state ON jobs (state, sweep_id, id);
CREATE UNIQUE INDEX jobs_by_lease_token ON jobs (lease_token) WHERE lease_token IS NOT NULL;

-- The same tables, columns and checks, keyed by point_id.
CREATE TABLE results_v9 (
  point_id           INTEGER PRIMARY KEY,  -- sweep_points.point_id
  point_key          TEXT NOT NULL,        -- the point's key, as in sweep_points (not indexed)
  status             TEXT NOT NULL CHECK (status = 'OK' OR status = 'SINGULAR'
                                        OR status = 'DIVERGED' OR status = 'FAILED'),
  error              TEXT NOT NULL,
  stop_time          NOT NULL,
  tracking_error_max NOT NULL,
  mu_min             NOT NULL,
  mu_mean            NOT NULL,
  mu_max             NOT NULL,
  drift_norm         NOT NULL,
  drift_cycles       INTEGER NOT NULL,
  lambda1            NOT NULL,
  lambda2            NOT NULL,
  dim_l,
  dim_l_reason       TEXT NOT NULL,
  joints             INTEGER NOT NULL,
  computed_at        NOT NULL,
  q0                 BLOB NOT NULL,
  transient_cycles   INTEGER NOT NULL DEFAULT 0 CHECK (transient_cycles >= 0),
  settled            INTEGER NOT NULL DEFAULT 0 CHECK (settled IN (0, 1)),
  regime             TEXT NOT NULL DEFAULT 'UNSETTLED'
                     CHECK (regime = 'PERIODIC' OR regime = 'CHAOTIC' OR regime = 'UNSETTLED'),
  settle_step        DEFAULT NULL,
  dim_l_min          DEFAULT NULL,
  dim_l_max          DEFAULT NULL,
  dim_l_std          DEFAULT NULL,
  dim_l_blocks       BLOB DEFAULT NULL,
  settle_steps       BLOB NOT NULL DEFAULT x''
);
INSERT INTO results_v9
  SELECT m.id, r.* FROM results r JOIN point_ids_v9 m USING (point_key) ORDER BY m.id;

CREATE TABLE result_joints_v9 (
  point_id           INTEGER NOT NULL REFERENCES results_v9 (point_id),
  joint              INTEGER NOT NULL CHECK (joint >= 0),
  drift              NOT NULL,
  dc                 NOT NULL,
  dim_c,
  dim_c_r2,
  has_spectrum       INTEGER NOT NULL CHECK (has_spectrum IN (0, 1)),
  spectrum_dc,
  has_phase_plane    INTEGER NOT NULL CHECK (has_phase_plane IN (0, 1)),
  has_response       INTEGER NOT NULL CHECK (has_response IN (0, 1)),
  fit_k,
  fit_a,
  fit_b,
  fit_alpha,
  fit_rms_db,
  fit_error          TEXT,
  box_j              BLOB,
  box_eps            BLOB,
  box_counts         BLOB,
  spectrum_ratio     BLOB,
  spectrum_magnitude BLOB,
  phase_q            BLOB,
  phase_qd           BLOB,
  response_w         BLOB,
  response_re        BLOB,
  response_im        BLOB,
  response_bins      BLOB,
  dim_c_stderr       DEFAULT NULL,
  PRIMARY KEY (point_id, joint),
  CHECK ((dim_c IS NULL) = (dim_c_r2 IS NULL) AND (dim_c IS NULL) = (box_j IS NULL)),
  CHECK (has_spectrum = (spectrum_ratio IS NOT NULL) AND has_spectrum = (spectrum_dc IS NOT NULL)),
  CHECK (has_phase_plane = (phase_q IS NOT NULL)),
  CHECK (has_response = (response_w IS NOT NULL) AND has_response = (fit_error IS NOT NULL))
);
INSERT INTO result_joints_v9
  SELECT m.id, j.joint, j.drift, j.dc, j.dim_c, j.dim_c_r2, j.has_spectrum, j.spectrum_dc,
         j.has_phase_plane, j.has_response, j.fit_k, j.fit_a, j.fit_b, j.fit_alpha, j.fit_rms_db,
         j.fit_error, j.box_j, j.box_eps, j.box_counts, j.spectrum_ratio, j.spectrum_magnitude,
         j.phase_q, j.phase_qd, j.response_w, j.response_re, j.response_im, j.response_bins,
         j.dim_c_stderr
  FROM result_joints j JOIN point_ids_v9 m USING (point_key) ORDER BY m.id, j.joint;

CREATE TABLE result_lyapunov_v9 (
  point_id          INTEGER PRIMARY KEY REFERENCES results_v9 (point_id),
  kaplan_yorke      NOT NULL,
  step_seconds      NOT NULL,
  steps_per_cycle   NOT NULL,
  exponents         BLOB NOT NULL,
  block_std         BLOB NOT NULL,
  convergence_steps BLOB NOT NULL,
  convergence       BLOB NOT NULL
);
INSERT INTO result_lyapunov_v9
  SELECT m.id, l.kaplan_yorke, l.step_seconds, l.steps_per_cycle, l.exponents, l.block_std,
         l.convergence_steps, l.convergence
  FROM result_lyapunov l JOIN point_ids_v9 m USING (point_key) ORDER BY m.id;

-- A key's rows in every sweep, by its point id: the sweeps a stored result
-- changes. Ids are given in index order, so new points append to it.
CREATE INDEX sweep_points_by_point_id ON sweep_points (point_id);

-- Children first, so that nothing refers to the results dropped; renaming
-- results_v9 renames what refers to it.
DROP TABLE result_lyapunov;
DROP TABLE result_joints;
DROP TABLE results;
DROP TABLE point_ids_v9;
ALTER TABLE results_v9 RENAME TO results;
ALTER TABLE result_joints_v9 RENAME TO result_joints;
ALTER TABLE result_lyapunov_v9 RENAME TO result_lyapunov;
UPDATE schema_meta SET value = 9 WHERE key = 'schema_version';
