cmake_minimum_required(VERSION 3.25)
project(clpsweep VERSION 0.1.0 LANGUAGES CXX)

# Everything is built by targets; no global include directories or flags
# beyond the language standard and the build type.
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")

option(CLPSWEEP_BUILD_TESTS "Build the tests" ON)
option(CLPSWEEP_BUILD_BENCHMARKS "Build the benchmarks" ON)
# The fuzz targets of tests/fuzz/ linked with libFuzzer (needs clang; see
# scripts/fuzz.sh) rather than with the corpus-replay main the tests use.
option(CLPSWEEP_FUZZ "Link the fuzz targets with libFuzzer" OFF)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(FFTW3 REQUIRED)
find_package(OpenMP REQUIRED)
find_package(absl REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(CLI11 2.1 REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(Threads REQUIRED)
# cpp-httplib (the coordinator's metrics endpoint) is Debian's compiled
# library, found through pkg-config, whose flags match how it was built.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

include(ClpsweepWarnings)

if(CLPSWEEP_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  include(GoogleTest)
endif()

add_subdirectory(engine)
add_subdirectory(common)
add_subdirectory(proto)
add_subdirectory(web)
add_subdirectory(server)
add_subdirectory(worker)
add_subdirectory(client)
if(CLPSWEEP_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(CLPSWEEP_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()

# `cmake --install build --prefix /usr/local` puts the three programs in
# PREFIX/bin (what deploy/docker and deploy/systemd expect).
include(GNUInstallDirs)
install(TARGETS clpsweep-server clpsweep-worker clpsweep
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
