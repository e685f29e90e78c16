#!/usr/bin/env bash
# Runs the whole benchmark suite of docs/BENCHMARKS.md on a built tree.
#   scripts/bench.sh           full size: each figure the fastest of 3 runs
#   scripts/bench.sh --quick   the smoke run of CI: everything runs once, briefly
set -euo pipefail
cd "$(dirname "$0")/.."
quick=0
if [[ ${1:-} == --quick ]]; then quick=1; fi
if [[ ! -x build/bench/clpsweep_bench ]]; then
  echo "bench: build first (scripts/build.sh)" >&2
  exit 2
fi
# Single-threaded figures on one core when taskset is there.
pin=()
if command -v taskset >/dev/null && (($(nproc) > 1)); then pin=(taskset -c 1); fi
if ((quick)); then
  build/bench/clpsweep_bench --benchmark_min_time=0.01 >/dev/null
  build/bench/clpsweep_peers_bench --benchmark_min_time=0.01 >/dev/null
  build/bench/clpsweep_service_bench --quick
  build/bench/clpsweep_settle_rule --quick >/dev/null
  build/bench/clpsweep_lockstep_bench --benchmark_filter=BM_Steps --benchmark_min_time=0.01 \
    >/dev/null
  build/bench/clpsweep_map_points --part synthetic >/dev/null
  build/bench/clpsweep_queries_bench --quick >/dev/null
  echo "benchmarks: smoke run OK"
  exit 0
fi
repeat=(--benchmark_repetitions=3 --benchmark_report_aggregates_only=false)
"${pin[@]}" build/bench/clpsweep_peers_bench --benchmark_min_time=0.3 "${repeat[@]}"
"${pin[@]}" build/bench/clpsweep_bench --benchmark_filter='BM_Step|BoxCount|Spectrum|DefaultPoint' \
  --benchmark_min_time=0.1 "${repeat[@]}"
build/bench/clpsweep_bench --benchmark_filter=BM_Batch --benchmark_min_time=0.1 "${repeat[@]}"
build/bench/clpsweep_service_bench
build/bench/clpsweep_service_bench --part settle --repeat 3
build/bench/clpsweep_settle_rule
"${pin[@]}" build/bench/clpsweep_lockstep_bench --benchmark_filter=BM_Steps \
  --benchmark_repetitions=3 --benchmark_min_time=0.3
"${pin[@]}" build/bench/clpsweep_lockstep_bench --benchmark_filter='BM_SettledPoints|BM_DefaultPoint3R'
build/bench/clpsweep_map_points --part synthetic
build/bench/clpsweep_queries_bench
build/tests/clpsweep_load --clients 16 --watchers 8 --workers 2 --points 800
# The dashboard's figures, in a headless Chromium (when there is one).
if command -v chromium >/dev/null; then python3 bench/dashboard_bench.py --bin build; fi
