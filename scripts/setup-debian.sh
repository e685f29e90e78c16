#!/usr/bin/env bash
# Installs the Debian 12 packages clpsweep needs. Idempotent; needs root (or
# sudo) and the Debian package mirrors.
#   scripts/setup-debian.sh             what the build and every test need
#   scripts/setup-debian.sh --main-job  only what the build and the main job
#                                       need (no Slurm, munge, podman...)
#   scripts/setup-debian.sh --fuzz      everything, and clang with libFuzzer
#                                       (scripts/fuzz.sh)
set -euo pipefail

# The build (its configure step finds GoogleTest, Google Benchmark and KDL
# too) and the man page; gnuplot draws the pictures.
packages=(
  build-essential cmake ninja-build pkg-config git ca-certificates
  libeigen3-dev libfftw3-dev libabsl-dev nlohmann-json3-dev libcli11-dev
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libsqlite3-dev libssl-dev openssl libcpp-httplib-dev gnuplot-nox
  libgtest-dev libgmock-dev libbenchmark-dev liborocos-kdl-dev help2man
)
# The tests: the Python client's, and the deploy tests (a real Slurm
# cluster, network namespaces, the manifests' checks, the container image
# built and run with podman, runc as its runtime, a Debian base image made
# with debootstrap).
test_packages=(
  python3 python3-grpcio python3-protobuf python3-numpy python3-pytest python3-pandas
  slurmctld slurmd slurm-client munge iproute2 python3-yaml docker-compose
  podman runc debootstrap
  # The dashboard's tests in a real headless browser (tests/web/).
  chromium
)
# scripts/fuzz.sh only: clang and its libFuzzer and sanitizer runtimes.
fuzz_packages=(clang libclang-rt-14-dev)
case ${1:-} in
  --main-job) ;;
  --fuzz) packages+=("${test_packages[@]}" "${fuzz_packages[@]}") ;;
  "") packages+=("${test_packages[@]}") ;;
  *) echo "setup-debian.sh: unknown option $1 (--main-job or --fuzz)" >&2; exit 2 ;;
esac

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]} == 0)); then
  echo "setup: all ${#packages[@]} packages present"
  exit 0
fi
sudo=""
if [[ $(id -u) -ne 0 ]]; then sudo="sudo"; fi
echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -q
$sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
