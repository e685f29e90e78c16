#!/usr/bin/env bash
# Installs what is missing, builds everything and runs every test, then a
# short smoke run of the benchmarks (it must run, not meet any goal).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-debian.sh
scripts/build.sh
ctest --test-dir build --output-on-failure -j"$(nproc)"
scripts/bench.sh --quick
