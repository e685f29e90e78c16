# The worker: a library (lease loop, heartbeats, uploads) and a thin main.
add_library(clpsweep_worker worker.cc)
target_include_directories(clpsweep_worker PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_worker
  PUBLIC absl::status
  PRIVATE clpsweep_wire clpsweep::engine clpsweep_common gRPC::grpc++ absl::strings OpenMP::OpenMP_CXX Threads::Threads)
clpsweep_target_defaults(clpsweep_worker)

add_executable(clpsweep-worker main.cc)
target_link_libraries(clpsweep-worker PRIVATE clpsweep_worker clpsweep_common CLI11::CLI11
  gRPC::grpc++_reflection Threads::Threads)
clpsweep_target_defaults(clpsweep-worker)
