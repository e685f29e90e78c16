#!/usr/bin/env bash
# The main job: installs what is missing, builds, and runs a study on this
# machine with the embedded coordinator: examples/small-sweep.json (3R and
# 4R arms, r from 0.5 to 2.5 m, rho = 0.1 m), results in out/small/.
# Extra arguments go to `clpsweep run` (e.g. --threads 1); for another
# spec, call build/client/clpsweep run SPEC.json directly.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-debian.sh
scripts/build.sh
build/client/clpsweep run examples/small-sweep.json --out out/small "$@"
build/client/clpsweep simulate --robot 3 --r 1 --rho 0.1 --w0 3
