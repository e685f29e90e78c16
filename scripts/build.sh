#!/usr/bin/env bash
# Configures and builds clpsweep in ./build (Release with debug info).
# Usage: scripts/build.sh [--target NAME...] [extra cmake -D options]
#   --target NAME...  build only these targets (and what they need), e.g.
#                     `--target clpsweep` for the client alone; default all
set -euo pipefail
cd "$(dirname "$0")/.."
targets=()
if [[ ${1:-} == --target ]]; then
  shift
  while (($#)) && [[ $1 != -* ]]; do targets+=("$1"); shift; done
  ((${#targets[@]})) || { echo "build.sh: --target needs a target name" >&2; exit 2; }
fi
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "$@" >/dev/null
if ((${#targets[@]})); then
  cmake --build build -j"$(nproc)" --target "${targets[@]}"
else
  cmake --build build -j"$(nproc)"
fi
