-- Version 7 to 8: a sweep too large to write in one transaction is created
-- without its points, which the coordinator holding the file then writes a
-- few thousand at a time, in index order, after the submission has returned
-- (the next coordinator on the file goes on where a stopped one left off).
-- points_to_write counts the points of the sweep's grid not yet in
-- sweep_points; the sweep's points_total counts them too, so it is not done
-- before they are written and run. 0 for every sweep written whole.
ALTER TABLE sweeps ADD COLUMN points_to_write INTEGER NOT NULL DEFAULT 0
  CHECK (points_to_write >= 0);
UPDATE schema_meta SET value = 8 WHERE key = 'schema_version';
