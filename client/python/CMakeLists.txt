# The Python client (client/python/README.md). Its protobuf and gRPC modules
# are generated here, into the build tree (never into the source tree):
# ${CMAKE_CURRENT_BINARY_DIR}/gen/clpsweep/v1/clpsweep_pb2{,_grpc}.py. The
# package finds them through $CLPSWEEP_PYTHON_GEN and mounts gen/clpsweep/ as
# part of itself, so that `clpsweep.v1` (what the generated gRPC module
# imports) resolves into gen/ (see clpsweep/__init__.py).
set(CLPSWEEP_PYTHON "/usr/bin/python3" CACHE FILEPATH
  "Python for the Python client's tests (Debian's, with python3-grpcio)")

set(CLPSWEEP_PYTHON_GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(CLPSWEEP_PYTHON_PROTO ${PROJECT_SOURCE_DIR}/proto/clpsweep/v1/clpsweep.proto)
set(CLPSWEEP_PYTHON_GENERATED
  ${CLPSWEEP_PYTHON_GEN}/clpsweep/v1/clpsweep_pb2.py
  ${CLPSWEEP_PYTHON_GEN}/clpsweep/v1/clpsweep_pb2_grpc.py)

if(TARGET protobuf::protoc)
  set(CLPSWEEP_PROTOC $<TARGET_FILE:protobuf::protoc>)
else()
  set(CLPSWEEP_PROTOC ${Protobuf_PROTOC_EXECUTABLE})
endif()
if(TARGET gRPC::grpc_python_plugin)
  set(CLPSWEEP_GRPC_PYTHON_PLUGIN $<TARGET_FILE:gRPC::grpc_python_plugin>)
else()
  find_program(CLPSWEEP_GRPC_PYTHON_PLUGIN_PATH grpc_python_plugin REQUIRED
    DOC "gRPC's protoc plugin for Python (Debian: protobuf-compiler-grpc)")
  set(CLPSWEEP_GRPC_PYTHON_PLUGIN ${CLPSWEEP_GRPC_PYTHON_PLUGIN_PATH})
endif()

add_custom_command(
  OUTPUT ${CLPSWEEP_PYTHON_GENERATED}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${CLPSWEEP_PYTHON_GEN}
  COMMAND ${CLPSWEEP_PROTOC}
    --python_out=${CLPSWEEP_PYTHON_GEN}
    --grpc_out=${CLPSWEEP_PYTHON_GEN}
    --plugin=protoc-gen-grpc=${CLPSWEEP_GRPC_PYTHON_PLUGIN}
    -I${PROJECT_SOURCE_DIR}/proto
    ${CLPSWEEP_PYTHON_PROTO}
  DEPENDS ${CLPSWEEP_PYTHON_PROTO}
  COMMENT "Generating the Python modules of clpsweep/v1/clpsweep.proto"
  VERBATIM)
add_custom_target(clpsweep_python ALL DEPENDS ${CLPSWEEP_PYTHON_GENERATED})

if(CLPSWEEP_BUILD_TESTS)
  # A warning now rather than a puzzle later; the test itself fails with
  # the same advice (tests/conftest.py).
  execute_process(
    COMMAND ${CLPSWEEP_PYTHON} -c "import grpc, google.protobuf, numpy, pytest"
    RESULT_VARIABLE clpsweep_python_ok OUTPUT_QUIET ERROR_QUIET)
  if(NOT clpsweep_python_ok EQUAL 0)
    message(WARNING "${CLPSWEEP_PYTHON} cannot import grpc, google.protobuf, numpy and pytest: "
      "the test python_client will fail. Install them with: apt-get install -y "
      "--no-install-recommends python3-grpcio python3-protobuf python3-numpy python3-pytest")
  endif()

  add_test(NAME python_client
    COMMAND ${CLPSWEEP_PYTHON} -m pytest -q client/python/tests
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  # test_install.py makes a virtual environment and pip-installs into it,
  # which takes half a minute or more on a loaded machine.
  set_tests_properties(python_client PROPERTIES
    TIMEOUT 300
    LABELS python
    ENVIRONMENT
      "CLPSWEEP_PYTHON_GEN=${CLPSWEEP_PYTHON_GEN};CLPSWEEP_SERVER_BIN=$<TARGET_FILE:clpsweep-server>;CLPSWEEP_WORKER_BIN=$<TARGET_FILE:clpsweep-worker>;CLPSWEEP_CLIENT_BIN=$<TARGET_FILE:clpsweep>;PYTHONPATH=${CMAKE_CURRENT_SOURCE_DIR};PYTHONDONTWRITEBYTECODE=1")
endif()
