#!/usr/bin/env bash
# The main job: installs what is missing, builds, and runs one study point
# (the paper's Fig. 3 case: a 3R arm at r = 1 m, rho = 0.1 m, w0 = 3 rad/s,
# 500 cycles), printing its metrics.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-debian.sh
scripts/build.sh
build/client/clpsweep simulate --robot 3 --r 1 --rho 0.1 --w0 3 "$@"
