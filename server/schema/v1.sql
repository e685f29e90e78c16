-- The clpsweep store's schema, version 1: what every store starts from. A
-- new file is made at version 1 and migrated up by to-vN.sql in turn, so a
-- new file and a migrated one have the same schema by construction.
-- SCHEMA.md (beside this folder) describes every table and column.
-- Conventions: times are Unix seconds; float64 columns have no declared
-- type (a REAL column would read -0.0 back as +0.0); BLOB arrays are
-- little-endian float64 ("f64[]") or int64 ("i64[]"); NULL marks an absent
-- optional value.

-- Store-wide facts: ('schema_version', N).
CREATE TABLE schema_meta (
  key   TEXT PRIMARY KEY NOT NULL,
  value INTEGER NOT NULL
);

-- Store-wide counters: 'next_lease_token' (the fencing token the next lease
-- gets; tokens are unique and increasing over the store's life) and
-- 'leases_expired' (leases that expired, over the store's life).
CREATE TABLE counters (
  name  TEXT PRIMARY KEY NOT NULL,
  value INTEGER NOT NULL
);

-- One row per submitted sweep; ids increase, so a larger id is a newer sweep.
CREATE TABLE sweeps (
  id             INTEGER PRIMARY KEY,
  name           TEXT NOT NULL,
  spec           BLOB NOT NULL,      -- the submitted clpsweep.v1.SweepSpec, serialized
  points_per_job INTEGER NOT NULL CHECK (points_per_job >= 1),
  cancelled      INTEGER NOT NULL DEFAULT 0 CHECK (cancelled IN (0, 1)),
  created_at     NOT NULL,           -- float64, s
  updated_at     NOT NULL            -- float64, s: the last change to the sweep or its points
);

-- The grid points of each sweep. A point's result is in results under
-- point_key, shared by every sweep holding the same key.
CREATE TABLE sweep_points (
  sweep_id      INTEGER NOT NULL REFERENCES sweeps (id),
  idx           INTEGER NOT NULL,    -- grid position: robots, resolvers, r, rho, w0 (fastest)
  robot         INTEGER NOT NULL,    -- index into the spec's robots
  resolver      INTEGER NOT NULL,    -- index into the spec's resolvers
  joints        INTEGER NOT NULL,    -- joints of the robot
  resolver_kind TEXT NOT NULL CHECK (resolver_kind IN ('clp', 'olp', 'dls', 'gp')),
  r             NOT NULL,            -- float64, m
  rho           NOT NULL,            -- float64, m
  w0            NOT NULL,            -- float64, rad/s
  point_key     TEXT NOT NULL,       -- hex SHA-256 of the point's inputs
  cached        INTEGER NOT NULL CHECK (cached IN (0, 1)),  -- had a non-FAILED result at creation
  PRIMARY KEY (sweep_id, idx)
) WITHOUT ROWID;
CREATE INDEX sweep_points_by_key ON sweep_points (point_key);

-- One result per point key, stored once. A FAILED result may be replaced by
-- a later non-FAILED one; any other result is final.
CREATE TABLE results (
  point_key          TEXT PRIMARY KEY NOT NULL,
  status             TEXT NOT NULL CHECK (status IN ('OK', 'SINGULAR', 'DIVERGED', 'FAILED')),
  error              TEXT NOT NULL,  -- '' for OK
  stop_time          NOT NULL,       -- float64, s (SINGULAR, DIVERGED)
  tracking_error_max NOT NULL,       -- float64, m
  mu_min             NOT NULL,       -- float64, m^2
  mu_mean            NOT NULL,       -- float64, m^2
  mu_max             NOT NULL,       -- float64, m^2
  drift_norm         NOT NULL,       -- float64, rad per cycle
  drift_cycles       INTEGER NOT NULL,
  lambda1            NOT NULL,       -- float64, m^2
  lambda2            NOT NULL,       -- float64, m^2
  dim_l,                             -- float64 or NULL (undefined; see dim_l_reason)
  dim_l_reason       TEXT NOT NULL,
  joints             INTEGER NOT NULL,  -- rows of result_joints for this key, joint 0 .. joints-1
  computed_at        NOT NULL,       -- float64, s: when the store received it
  q0                 BLOB NOT NULL   -- f64[], rad: the initial posture used
  -- (version 2 adds columns here: kMigrations)
) WITHOUT ROWID;

-- Per-joint metrics of a result. Scalars first, arrays last, so reading the
-- scalars never touches the arrays' pages.
CREATE TABLE result_joints (
  point_key          TEXT NOT NULL REFERENCES results (point_key),
  joint              INTEGER NOT NULL CHECK (joint >= 0),
  drift              NOT NULL,       -- float64, rad per cycle
  dc                 NOT NULL,       -- float64, rad/s: |X_i(0)|
  dim_c,                             -- float64 or NULL (not computed)
  dim_c_r2,                          -- float64, NULL iff dim_c is
  has_spectrum       INTEGER NOT NULL CHECK (has_spectrum IN (0, 1)),
  spectrum_dc,                       -- float64, NULL iff has_spectrum = 0
  has_phase_plane    INTEGER NOT NULL CHECK (has_phase_plane IN (0, 1)),
  has_response       INTEGER NOT NULL CHECK (has_response IN (0, 1)),
  fit_k,                             -- float64, NULL: no fit (21)
  fit_a,                             -- float64, (rad/s)^alpha
  fit_b,                             -- float64, (rad/s)^alpha
  fit_alpha,                         -- float64
  fit_rms_db,                        -- float64, dB
  fit_error          TEXT,           -- why the fit is absent; NULL iff has_response = 0
  box_j              BLOB,           -- i64[]: levels j; NULL iff dim_c is
  box_eps            BLOB,           -- f64[]: eps = 2^-j
  box_counts         BLOB,           -- i64[]: boxes touched N(eps)
  spectrum_ratio     BLOB,           -- f64[]: w/w0; NULL iff has_spectrum = 0
  spectrum_magnitude BLOB,           -- f64[]: |X_i|, rad/s, as long as spectrum_ratio
  phase_q            BLOB,           -- f64[]: q_i, rad; NULL iff has_phase_plane = 0
  phase_qd           BLOB,           -- f64[]: qd_i, rad/s, as long as phase_q
  response_w         BLOB,           -- f64[]: band frequency, rad/s; NULL iff has_response = 0
  response_re        BLOB,           -- f64[]: Re G, rad/m
  response_im        BLOB,           -- f64[]: Im G, rad/m
  response_bins      BLOB,           -- i64[]: DFT bins per band
  -- (version 2 adds a column after the table's last: kMigrations)
  PRIMARY KEY (point_key, joint),
  CHECK ((dim_c IS NULL) = (dim_c_r2 IS NULL) AND (dim_c IS NULL) = (box_j IS NULL)),
  CHECK (has_spectrum = (spectrum_ratio IS NOT NULL) AND has_spectrum = (spectrum_dc IS NOT NULL)),
  CHECK (has_phase_plane = (phase_q IS NOT NULL)),
  CHECK (has_response = (response_w IS NOT NULL) AND has_response = (fit_error IS NOT NULL))
);

-- Jobs: a few points of one sweep, handed to workers under leases.
-- lease_token, worker_id and lease_expires_at describe the latest lease; it
-- is current only while state = 'LEASED'.
CREATE TABLE jobs (
  id               INTEGER PRIMARY KEY,
  sweep_id         INTEGER NOT NULL REFERENCES sweeps (id),
  state            TEXT NOT NULL
                   CHECK (state IN ('QUEUED', 'LEASED', 'DONE', 'FAILED', 'CANCELLED')),
  attempts         INTEGER NOT NULL DEFAULT 0,  -- leases that used an attempt
  lease_token      INTEGER,                     -- NULL before the first lease
  worker_id        TEXT,
  lease_expires_at,                             -- float64, s
  last_error       TEXT NOT NULL DEFAULT '',
  created_at       NOT NULL,                    -- float64, s
  updated_at       NOT NULL                     -- float64, s: the last change of state
);
CREATE INDEX jobs_by_state ON jobs (state, sweep_id, id);
CREATE INDEX jobs_by_sweep ON jobs (sweep_id, state);
CREATE UNIQUE INDEX jobs_by_lease_token ON jobs (lease_token);

-- The points of each job: sweep_points (jobs.sweep_id, idx). Every point of
-- a sweep without a non-FAILED result at its creation is in exactly one job.
CREATE TABLE job_points (
  job_id INTEGER NOT NULL REFERENCES jobs (id),
  idx    INTEGER NOT NULL,
  PRIMARY KEY (job_id, idx)
) WITHOUT ROWID;

INSERT INTO schema_meta (key, value) VALUES ('schema_version', 1);
INSERT INTO counters (name, value) VALUES ('next_lease_token', 1), ('leases_expired', 0);
