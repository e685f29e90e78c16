# syntax=docker/dockerfile:1
#
# One image holding the three clpsweep programs:
#
#   clpsweep-server   the coordinator (gRPC on 7461, Prometheus metrics on 9461)
#   clpsweep-worker   a worker (OpenMP over the container's CPUs)
#   clpsweep          the client
#
# Build it from the repository root (the build context is the whole tree):
#
#   docker build -f deploy/docker/Dockerfile -t clpsweep:0.1.0 .
#
# The image has no ENTRYPOINT: the first word of the command names the
# program, so one image serves every role (compose.yaml and deploy/k8s/ pass
# the program and its flags as the command):
#
#   docker run --rm clpsweep:0.1.0 clpsweep-worker --help
#   docker run --rm clpsweep:0.1.0 clpsweep simulate --robot 3 --r 1 --rho 0.1 --json
#
# Without a command it prints the client's help. `clpsweep plot` (and the
# plots of `clpsweep run --preset`) need gnuplot, which this image leaves out
# on purpose: plot on a workstation with gnuplot-nox, against the
# coordinator.

# ---------------------------------------------------------------- build stage
FROM debian:12 AS build

# The build dependencies of scripts/setup-debian.sh, less what only the tests,
# the benchmarks and the plots need (gtest, gmock, benchmark, gnuplot, the
# Python modules).
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      build-essential \
      ca-certificates \
      cmake \
      ninja-build \
      pkg-config \
      libabsl-dev \
      libcli11-dev \
      libcpp-httplib-dev \
      libeigen3-dev \
      libfftw3-dev \
      libgrpc++-dev \
      libprotobuf-dev \
      libsqlite3-dev \
      libssl-dev \
      nlohmann-json3-dev \
      protobuf-compiler \
      protobuf-compiler-grpc \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /src
# Only the sources the three programs are built from, so that a build/ or
# out/ folder in the working tree never reaches the image (and a stale
# CMakeCache.txt never confuses the configure step below).
COPY CMakeLists.txt ./
COPY cmake/ cmake/
COPY engine/ engine/
COPY common/ common/
COPY proto/ proto/
COPY web/ web/
COPY server/ server/
COPY worker/ worker/
COPY client/ client/
COPY presets/ presets/

RUN cmake -S . -B build -G Ninja \
      -DCMAKE_BUILD_TYPE=Release \
      -DCLPSWEEP_BUILD_TESTS=OFF \
      -DCLPSWEEP_BUILD_BENCHMARKS=OFF \
 && cmake --build build --target clpsweep-server clpsweep-worker clpsweep \
 && cmake --install build --prefix /usr/local --strip

# -------------------------------------------------------------- runtime stage
FROM debian:12-slim AS runtime

# Exactly the packages that own the shared libraries the three programs link
# (ldd on each, then dpkg -S; tests/deploy/manifests_test.py recomputes this
# and fails when a library's package is missing here). libc6, libgcc-s1 and
# zlib1g are part of every Debian system and need no mention.
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libabsl20220623 \
      libbrotli1 \
      libc-ares2 \
      libcpp-httplib0.11 \
      libfftw3-double3 \
      libgomp1 \
      libgrpc++1.51 \
      libgrpc29 \
      libprotobuf32 \
      libre2-9 \
      libsqlite3-0 \
      libssl3 \
      libstdc++6 \
 && rm -rf /var/lib/apt/lists/*

COPY --from=build /usr/local/bin/clpsweep-server /usr/local/bin/clpsweep-server
COPY --from=build /usr/local/bin/clpsweep-worker /usr/local/bin/clpsweep-worker
COPY --from=build /usr/local/bin/clpsweep /usr/local/bin/clpsweep

# A fixed uid and gid, so that volume ownership and Kubernetes' runAsUser /
# fsGroup (10001 in deploy/k8s/) agree with the image.
RUN groupadd --system --gid 10001 clpsweep \
 && useradd --system --uid 10001 --gid clpsweep --home-dir /var/lib/clpsweep \
      --shell /usr/sbin/nologin clpsweep \
 && install -d -o clpsweep -g clpsweep -m 0750 /var/lib/clpsweep

USER 10001:10001
WORKDIR /var/lib/clpsweep
# The coordinator's SQLite file (with its -wal and -shm companions) lives
# here; mount a volume on a local file system (SQLite's locking does not
# work over NFS).
VOLUME ["/var/lib/clpsweep"]

# 7461: gRPC (clients and workers; grpc.health.v1 without a token).
# 9461: Prometheus metrics of the coordinator (GET /metrics, no token).
EXPOSE 7461 9461

CMD ["clpsweep", "--help"]
