-- Version 2 to 3: LYAPUNOV, in a table of its own (a row only for a result
-- whose point asked for it), so results without it are untouched.
CREATE TABLE result_lyapunov (
  point_key         TEXT PRIMARY KEY NOT NULL REFERENCES results (point_key),
  kaplan_yorke      NOT NULL,        -- float64
  step_seconds      NOT NULL,        -- float64, s: dt
  steps_per_cycle   NOT NULL,        -- float64: 2 pi / (w0 dt)
  exponents         BLOB NOT NULL,   -- f64[]: per step, k of them
  block_std         BLOB NOT NULL,   -- f64[]: per step, k
  convergence_steps BLOB NOT NULL,   -- i64[]: the steps of the running estimates
  convergence       BLOB NOT NULL    -- f64[]: per step, k for each of convergence_steps
) WITHOUT ROWID;
UPDATE schema_meta SET value = 3 WHERE key = 'schema_version';
