-- Version 1 to 2: the transient and the uncertainties (engine 4). Results
-- stored by a version-1 build (engine 3 or older, which did not watch the
-- transient) read as a transient of 0 cycles, not settled, UNSETTLED, with
-- no settle steps, no dim_L blocks and no dim_C standard errors.
ALTER TABLE results ADD COLUMN transient_cycles INTEGER NOT NULL DEFAULT 0
  CHECK (transient_cycles >= 0);
ALTER TABLE results ADD COLUMN settled INTEGER NOT NULL DEFAULT 0 CHECK (settled IN (0, 1));
ALTER TABLE results ADD COLUMN regime TEXT NOT NULL DEFAULT 'UNSETTLED'
  CHECK (regime IN ('PERIODIC', 'CHAOTIC', 'UNSETTLED'));
ALTER TABLE results ADD COLUMN settle_step DEFAULT NULL;
ALTER TABLE results ADD COLUMN dim_l_min DEFAULT NULL;
ALTER TABLE results ADD COLUMN dim_l_max DEFAULT NULL;
ALTER TABLE results ADD COLUMN dim_l_std DEFAULT NULL;
ALTER TABLE results ADD COLUMN dim_l_blocks BLOB DEFAULT NULL;
ALTER TABLE results ADD COLUMN settle_steps BLOB NOT NULL DEFAULT x'';
ALTER TABLE result_joints ADD COLUMN dim_c_stderr DEFAULT NULL;
UPDATE schema_meta SET value = 2 WHERE key = 'schema_version';
