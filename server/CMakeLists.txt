# The store and the replies read from it (server/reads.h): no RPC, so that
# the client's query commands read a database file with it (--db) without
# the coordinator's service.
add_library(clpsweep_results
  metrics.cc
  reads.cc
  sqlite_store.cc
  surface.cc
)
target_include_directories(clpsweep_results PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_results
  PUBLIC clpsweep_wire clpsweep::engine absl::status absl::statusor
  PRIVATE clpsweep_common SQLite::SQLite3 absl::strings absl::str_format absl::span)
clpsweep_target_defaults(clpsweep_results)

# The coordinator: a library (logic, RPC edge) and a thin main.
add_library(clpsweep_server
  coordinator.cc
  embedded.cc
  metrics_http.cc
  result_check.cc
  service.cc
)
target_include_directories(clpsweep_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_server
  PUBLIC clpsweep_results clpsweep_wire clpsweep::engine clpsweep_common absl::status
  absl::statusor absl::synchronization
  PRIVATE PkgConfig::HTTPLIB gRPC::grpc++_reflection absl::strings absl::str_format absl::span)
clpsweep_target_defaults(clpsweep_server)

# The dashboard and its JSON API (server/http_api.h), on the HTTP listener.
add_library(clpsweep_dashboard http_api.cc)
target_include_directories(clpsweep_dashboard PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_dashboard
  PUBLIC clpsweep_server absl::status absl::statusor
  PRIVATE clpsweep_web clpsweep_refine clpsweep_common nlohmann_json::nlohmann_json
  protobuf::libprotobuf absl::strings absl::str_format)
clpsweep_target_defaults(clpsweep_dashboard)

add_executable(clpsweep-server main.cc)
target_link_libraries(clpsweep-server PRIVATE clpsweep_server clpsweep_dashboard CLI11::CLI11)
clpsweep_target_defaults(clpsweep-server)

if(CLPSWEEP_BUILD_TESTS)
  add_executable(server_test coordinator_test.cc metrics_test.cc result_check_test.cc
    sqlite_store_test.cc surface_test.cc http_api_test.cc)
  target_link_libraries(server_test PRIVATE clpsweep_server clpsweep_dashboard SQLite::SQLite3
    PkgConfig::HTTPLIB nlohmann_json::nlohmann_json GTest::gtest_main)
  clpsweep_target_defaults(server_test)
  gtest_discover_tests(server_test)
endif()
