# Small pieces shared by the server, the worker and the client.
# Files read and written whole: apart, so that the client's file formats
# (and their fuzz targets) need nothing more.
add_library(clpsweep_file file.cc)
target_include_directories(clpsweep_file PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_file PUBLIC absl::status absl::statusor absl::strings)
clpsweep_target_defaults(clpsweep_file)

add_library(clpsweep_common channel.cc log.cc number.cc secrets.cc)
target_include_directories(clpsweep_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_common PUBLIC clpsweep_file gRPC::grpc++ absl::status absl::statusor
  absl::strings absl::synchronization PRIVATE absl::str_format OpenSSL::Crypto)
clpsweep_target_defaults(clpsweep_common)

if(CLPSWEEP_BUILD_TESTS)
  add_executable(common_test file_test.cc log_test.cc number_test.cc status_macros_test.cc
    thread_pool_test.cc)
  target_link_libraries(common_test PRIVATE clpsweep_common Threads::Threads GTest::gtest_main)
  clpsweep_target_defaults(common_test)
  gtest_discover_tests(common_test)
endif()
