# The wire protocol: one library of generated messages and gRPC stubs, shared
# by the server, the worker and the client, plus the one place where wire
# messages are converted to and from the engine's domain types.
add_library(clpsweep_proto clpsweep/v1/clpsweep.proto)
set(CLPSWEEP_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${CLPSWEEP_PROTO_OUT})
protobuf_generate(TARGET clpsweep_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} PROTOC_OUT_DIR ${CLPSWEEP_PROTO_OUT})
protobuf_generate(TARGET clpsweep_proto LANGUAGE grpc
  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} PROTOC_OUT_DIR ${CLPSWEEP_PROTO_OUT})
target_include_directories(clpsweep_proto PUBLIC ${CLPSWEEP_PROTO_OUT})
target_link_libraries(clpsweep_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)

add_library(clpsweep_wire convert.cc)
target_include_directories(clpsweep_wire PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_wire PUBLIC clpsweep_proto clpsweep::engine absl::status
  absl::statusor PRIVATE absl::strings)
clpsweep_target_defaults(clpsweep_wire)

if(CLPSWEEP_BUILD_TESTS)
  add_executable(wire_test convert_test.cc)
  target_link_libraries(wire_test PRIVATE clpsweep_wire GTest::gtest_main)
  clpsweep_target_defaults(wire_test)
  gtest_discover_tests(wire_test)
endif()
