# The coordinator: a library (store, logic, RPC edge) and a thin main.
add_library(clpsweep_server
  coordinator.cc
  embedded.cc
  metrics.cc
  metrics_http.cc
  result_check.cc
  service.cc
  sqlite_store.cc
  surface.cc
)
target_include_directories(clpsweep_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_server
  PUBLIC clpsweep_wire clpsweep::engine clpsweep_common absl::status absl::statusor
  absl::synchronization
  PRIVATE SQLite::SQLite3 PkgConfig::HTTPLIB gRPC::grpc++_reflection absl::strings absl::str_format absl::span)
clpsweep_target_defaults(clpsweep_server)

add_executable(clpsweep-server main.cc)
target_link_libraries(clpsweep-server PRIVATE clpsweep_server CLI11::CLI11)
clpsweep_target_defaults(clpsweep-server)

if(CLPSWEEP_BUILD_TESTS)
  add_executable(server_test coordinator_test.cc metrics_test.cc result_check_test.cc
    sqlite_store_test.cc surface_test.cc)
  target_link_libraries(server_test PRIVATE clpsweep_server SQLite::SQLite3 PkgConfig::HTTPLIB
    GTest::gtest_main)
  clpsweep_target_defaults(server_test)
  gtest_discover_tests(server_test)
endif()
