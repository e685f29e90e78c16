# The worker: a library (lease loop, heartbeats, uploads, over the
# connection of connection.h) and a thin main.
add_library(clpsweep_worker connection.cc worker.cc)
target_include_directories(clpsweep_worker PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_worker
  PUBLIC clpsweep_proto clpsweep::engine absl::status absl::strings
  PRIVATE clpsweep_wire clpsweep_common gRPC::grpc++ OpenMP::OpenMP_CXX Threads::Threads)
clpsweep_target_defaults(clpsweep_worker)

add_executable(clpsweep-worker main.cc)
target_link_libraries(clpsweep-worker PRIVATE clpsweep_worker clpsweep_common CLI11::CLI11
  gRPC::grpc++_reflection Threads::Threads)
clpsweep_target_defaults(clpsweep-worker)

if(CLPSWEEP_BUILD_TESTS)
  add_executable(worker_test worker_test.cc)
  target_link_libraries(worker_test PRIVATE clpsweep_worker clpsweep_wire clpsweep::engine
    absl::strings absl::synchronization GTest::gtest_main)
  clpsweep_target_defaults(worker_test)
  gtest_discover_tests(worker_test)
endif()
