#!/usr/bin/env bash
# The main job: installs what is missing, builds, and reproduces the paper's
# Fig. 4 on this machine with the embedded coordinator: dim_C and dim_L
# against r for the 2R, 3R and 4R arms (rho = 0.1 m, w0 = 3 rad/s, 500
# cycles). It prints progress, then where the pictures, the CSV and the
# database are (out/fig4/). Extra arguments go to `clpsweep run` (e.g.
# --quick for a one-minute version, --threads 1).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-debian.sh
scripts/build.sh
build/client/clpsweep run --preset fig4 --out out/fig4 "$@"
