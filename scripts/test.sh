#!/usr/bin/env bash
# Installs what is missing, builds everything and runs every test, then a
# short smoke run of the benchmarks (it must run, not meet any goal).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-debian.sh
scripts/build.sh
ctest --test-dir build --output-on-failure -j"$(nproc)"
build/bench/clpsweep_bench --benchmark_min_time=0.01 >/dev/null
build/bench/clpsweep_peers_bench --benchmark_min_time=0.01 >/dev/null
build/bench/clpsweep_service_bench --quick
echo "benchmarks: smoke run OK"
