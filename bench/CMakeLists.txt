# Google Benchmark suite. `clpsweep_bench --benchmark_filter=...` runs a part;
# CI runs it with a short --benchmark_min_time as a smoke test.
add_executable(clpsweep_bench
  analysis_bench.cc
  engine_bench.cc
  lyapunov_bench.cc
)
target_link_libraries(clpsweep_bench PRIVATE clpsweep::engine benchmark::benchmark_main)
clpsweep_target_defaults(clpsweep_bench)

# The service figures (ingest rate, `clpsweep run` overhead); --quick in CI.
add_executable(clpsweep_service_bench service_bench.cc)
target_link_libraries(clpsweep_service_bench PRIVATE clpsweep_app clpsweep_cli clpsweep_server clpsweep_wire SQLite::SQLite3
  clpsweep::engine)
clpsweep_target_defaults(clpsweep_service_bench)

# The CLP step against its peers (Orocos KDL, generic Eigen) and its sin/cos
# floor, and exact box counting against plain point binning. KDL is needed
# only here and is optional: without it the KDL cases are left out, and the
# binary says so when it starts.
find_package(orocos_kdl QUIET)
add_executable(clpsweep_peers_bench peers_bench.cc)
target_link_libraries(clpsweep_peers_bench PRIVATE clpsweep::engine absl::str_format
  absl::strings benchmark::benchmark)
if(orocos_kdl_FOUND)
  target_include_directories(clpsweep_peers_bench SYSTEM PRIVATE ${orocos_kdl_INCLUDE_DIRS})
  target_link_libraries(clpsweep_peers_bench PRIVATE ${orocos_kdl_LIBRARIES})
  target_compile_definitions(clpsweep_peers_bench PRIVATE CLPSWEEP_HAVE_KDL)
  message(STATUS "clpsweep_peers_bench: with Orocos KDL ${orocos_kdl_VERSION}")
else()
  message(STATUS "clpsweep_peers_bench: Orocos KDL not found, its cases are left out")
endif()
clpsweep_target_defaults(clpsweep_peers_bench)

# The settling transient's rule against long runs over the fig4 range: its
# verdicts, errors and cost (docs/MODEL.md); --quick in CI.
add_executable(clpsweep_settle_rule settle_rule.cc)
target_link_libraries(clpsweep_settle_rule PRIVATE clpsweep::engine absl::str_format
  absl::strings OpenMP::OpenMP_CXX)
clpsweep_target_defaults(clpsweep_settle_rule)

# Points in lockstep against the one-point kernel, and a whole default point
# against a naive simulation-only loop built -O3 with libm
# (bench/naive_loop.h). The naive loop is a yardstick, not the engine: -O3
# is for it alone.
add_executable(clpsweep_lockstep_bench lockstep_bench.cc naive_loop.cc)
target_link_libraries(clpsweep_lockstep_bench PRIVATE clpsweep::engine absl::strings
  benchmark::benchmark_main)
clpsweep_target_defaults(clpsweep_lockstep_bench)
set_source_files_properties(naive_loop.cc PROPERTIES COMPILE_OPTIONS -O3)

# The points a regime map (client/map.h) spends to locate a boundary against
# the uniform grid that locates it as well (docs/BENCHMARKS.md).
add_executable(clpsweep_map_points map_points.cc)
target_link_libraries(clpsweep_map_points PRIVATE clpsweep_map clpsweep::engine absl::str_format
  absl::strings)
clpsweep_target_defaults(clpsweep_map_points)

# A finished sweep of synthetic results for the dashboard's figures
# (bench/dashboard_bench.py).
add_executable(clpsweep_dashboard_fill dashboard_fill.cc)
target_link_libraries(clpsweep_dashboard_fill PRIVATE clpsweep_server CLI11::CLI11)
clpsweep_target_defaults(clpsweep_dashboard_fill)

# Status, list and surfaces of a sweep of a million points against the scans
# they replaced, and the submission's time and peak RSS; --quick in CI.
add_executable(clpsweep_queries_bench queries_bench.cc)
target_link_libraries(clpsweep_queries_bench PRIVATE clpsweep_server SQLite::SQLite3
  absl::strings absl::str_format)
clpsweep_target_defaults(clpsweep_queries_bench)
