# Google Benchmark suite. `clpsweep_bench --benchmark_filter=...` runs a part;
# CI runs it with a short --benchmark_min_time as a smoke test.
add_executable(clpsweep_bench
  analysis_bench.cc
  engine_bench.cc
)
target_link_libraries(clpsweep_bench PRIVATE clpsweep::engine benchmark::benchmark_main)
clpsweep_target_defaults(clpsweep_bench)

# The service figures (ingest rate, `clpsweep run` overhead); --quick in CI.
add_executable(clpsweep_service_bench service_bench.cc)
target_link_libraries(clpsweep_service_bench PRIVATE clpsweep_cli clpsweep_server clpsweep_wire
  clpsweep::engine)
clpsweep_target_defaults(clpsweep_service_bench)
