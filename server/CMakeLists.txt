# The store on SQLite (server/store.h), on its own: it needs neither gRPC
# nor the coordinator. The schema's SQL files are compiled in
# (schema_sql.inc), and an edit to one makes the next build configure again.
file(GLOB CLPSWEEP_SCHEMA_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/schema/*.sql)
# (The glob sees a file added or removed; this, a file edited.)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CLPSWEEP_SCHEMA_FILES})
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/schema/v1.sql schema_text)
string(CONCAT CLPSWEEP_SCHEMA_INC
  "constexpr char kSchemaSql[] = R\"clpsweep_sql(${schema_text})clpsweep_sql\";\n"
  "constexpr const char* kMigrations[] = {\n")
# to-v2.sql, to-v3.sql, ... in the order of their numbers.
set(version 2)
while(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/schema/to-v${version}.sql)
  file(READ ${CMAKE_CURRENT_SOURCE_DIR}/schema/to-v${version}.sql schema_text)
  string(APPEND CLPSWEEP_SCHEMA_INC "    R\"clpsweep_sql(${schema_text})clpsweep_sql\",\n")
  math(EXPR version "${version} + 1")
endwhile()
string(APPEND CLPSWEEP_SCHEMA_INC "};")
configure_file(schema_sql.inc.in ${CMAKE_CURRENT_BINARY_DIR}/schema_sql.inc @ONLY)

add_library(clpsweep_store group_commit.cc sqlite_db.cc sqlite_schema.cc sqlite_store.cc
  store_rows.cc)
target_include_directories(clpsweep_store PUBLIC ${PROJECT_SOURCE_DIR}
  PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(clpsweep_store
  PUBLIC clpsweep::engine absl::status absl::statusor absl::synchronization
  PRIVATE SQLite::SQLite3 clpsweep_file absl::strings absl::str_format absl::span)
clpsweep_target_defaults(clpsweep_store)

# The replies read from the store (server/reads.h): no RPC service, so that
# the client's query commands read a database file with them (--db) without
# the coordinator.
add_library(clpsweep_results
  metrics.cc
  reads.cc
  surface.cc
)
target_include_directories(clpsweep_results PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_results
  PUBLIC clpsweep_store clpsweep_wire clpsweep::engine absl::status absl::statusor
  PRIVATE clpsweep_common absl::strings absl::str_format absl::span)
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
  PUBLIC clpsweep_results clpsweep_store clpsweep_wire clpsweep::engine clpsweep_common
  absl::status absl::statusor absl::synchronization
  PRIVATE PkgConfig::HTTPLIB gRPC::grpc++_reflection absl::strings absl::str_format absl::span)
clpsweep_target_defaults(clpsweep_server)

# The dashboard and its JSON API (server/http_api.h), on the HTTP listener.
add_library(clpsweep_dashboard http_api.cc)
target_include_directories(clpsweep_dashboard PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_dashboard
  PUBLIC clpsweep_server absl::status absl::statusor
  PRIVATE clpsweep_web clpsweep_refine clpsweep_map_plane clpsweep_common nlohmann_json::nlohmann_json
  protobuf::libprotobuf absl::strings absl::str_format)
clpsweep_target_defaults(clpsweep_dashboard)

add_executable(clpsweep-server main.cc)
target_link_libraries(clpsweep-server PRIVATE clpsweep_server clpsweep_dashboard CLI11::CLI11)
clpsweep_target_defaults(clpsweep-server)

if(CLPSWEEP_BUILD_TESTS)
  add_executable(server_test coordinator_test.cc group_commit_test.cc metrics_test.cc
    result_check_test.cc sqlite_store_test.cc surface_test.cc http_api_test.cc)
  target_link_libraries(server_test PRIVATE clpsweep_server clpsweep_dashboard clpsweep_map_plane
    SQLite::SQLite3
    PkgConfig::HTTPLIB nlohmann_json::nlohmann_json GTest::gtest_main)
  clpsweep_target_defaults(server_test)
  gtest_discover_tests(server_test)
endif()
