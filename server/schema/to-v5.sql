-- Version 4 to 5: the axes over the arms' size and the resolvers'
-- parameters. Points stored by a version-4 build read as link_scale 1 and
-- no recorded parameter (their resolver's own, in the sweep's spec).
ALTER TABLE sweep_points ADD COLUMN link_scale NOT NULL DEFAULT 1.0;  -- float64: links times this
ALTER TABLE sweep_points ADD COLUMN dls_lambda DEFAULT NULL;  -- float64, m: a DLS point's lambda
ALTER TABLE sweep_points ADD COLUMN gp_gain DEFAULT NULL;     -- float64: a GP point's k0
UPDATE schema_meta SET value = 5 WHERE key = 'schema_version';
