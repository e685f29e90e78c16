#!/usr/bin/env bash
# Fuzzes each target of tests/fuzz/ (the sweep-file parser, the wire-to-domain
# converters, the CSV reader) with libFuzzer under AddressSanitizer and
# UndefinedBehaviorSanitizer, for a bounded time each:
#   scripts/fuzz.sh [SECONDS]     (default 120 a target)
# It installs clang and libFuzzer when missing (scripts/setup-debian.sh
# --fuzz) and builds the targets with clang in build-fuzz/. Each target
# starts from its committed corpus (tests/fuzz/corpus/TARGET/, which ctest
# replays in the normal build); the inputs it adds go to
# build-fuzz/corpus/TARGET/. An input that crashes, trips a sanitizer or
# breaks a target's check is written to build-fuzz/artifacts/ and the script
# exits 1 naming it: once fixed, add it to the committed corpus.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-120}
targets=(fuzz_sweep_file fuzz_convert fuzz_csv)
scripts/setup-debian.sh --fuzz
launcher=()
if command -v ccache >/dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ "${launcher[@]}" \
  -DCLPSWEEP_FUZZ=ON -DCLPSWEEP_BUILD_BENCHMARKS=OFF \
  "-DCMAKE_CXX_FLAGS=-fsanitize=address,undefined,fuzzer-no-link -fno-sanitize-recover=undefined -fno-omit-frame-pointer" \
  >/dev/null
cmake --build build-fuzz -j"$(nproc)" --target "${targets[@]}"
status=0
for target in "${targets[@]}"; do
  corpus=build-fuzz/corpus/$target
  artifacts=build-fuzz/artifacts/$target
  mkdir -p "$corpus" "$artifacts"
  echo "fuzz: $target for $seconds s"
  log=build-fuzz/$target.log
  if build-fuzz/tests/fuzz/$target "$corpus" "tests/fuzz/corpus/$target" \
      -max_total_time="$seconds" -max_len=8192 -timeout=10 -rss_limit_mb=2048 \
      -artifact_prefix="$artifacts/" -print_final_stats=1 >"$log" 2>&1; then
    runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")
    echo "fuzz: $target: ${runs:-?} runs, nothing found ($(ls "$corpus" | wc -l) inputs in $corpus)"
  else
    status=1
    echo "fuzz: $target FOUND a failure; the input is in $artifacts:" >&2
    ls "$artifacts" >&2
    grep -E "ERROR|SUMMARY|fuzz_" "$log" | head -5 >&2 || true
  fi
done
exit $status
