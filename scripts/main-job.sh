#!/usr/bin/env bash
# The main job: reproduces the paper's Fig. 4 on this machine with the
# embedded coordinator: dim_C and dim_L against r for the 2R, 3R and 4R arms
# (rho = 0.1 m, w0 = 3 rad/s, 500 cycles). It installs only the Debian
# packages the build and the pictures need (scripts/setup-debian.sh
# --main-job), builds only the `clpsweep` program (the coordinator and the
# worker it runs are linked into it; scripts/test.sh builds the rest: the
# servers, the tests and the benchmarks), prints the sweep's progress, then
# where the pictures, the CSV and the database are (out/fig4/). Extra
# arguments go to `clpsweep run` (e.g. --quick for a one-minute version,
# --threads 1).
set -euo pipefail
cd "$(dirname "$0")/.."
started=$SECONDS
say() { printf 'main job [%dm%02ds]: %s\n' $(((SECONDS - started) / 60)) $(((SECONDS - started) % 60)) "$*"; }

say "1/3 the Debian packages the build and the pictures need (scripts/setup-debian.sh --main-job)"
scripts/setup-debian.sh --main-job

if [[ -x build/client/clpsweep ]]; then
  say "2/3 bringing build/client/clpsweep up to date (seconds when nothing changed)"
else
  say "2/3 building build/client/clpsweep alone (no tests, no benchmarks): about 90 build steps, most of the job's time on a fresh clone (about 8 minutes on 2 cores)"
fi
scripts/build.sh --target clpsweep

if [[ " $* " == *" --quick "* ]]; then
  say "3/3 the quick Fig. 4 (seconds)"
else
  say "3/3 the Fig. 4 sweep: 168 points and the r_s refinement, about a minute on 2 cores"
fi
build/client/clpsweep run --preset fig4 --out out/fig4 "$@"
say "done"
