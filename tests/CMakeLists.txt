# Tests that cross process or folder boundaries: the installed binaries run
# as a user would run them.
add_executable(cli_test cli_test.cc)
target_link_libraries(cli_test PRIVATE clpsweep::engine nlohmann_json::nlohmann_json
  GTest::gtest_main)
target_compile_definitions(cli_test PRIVATE CLPSWEEP_BIN="$<TARGET_FILE:clpsweep>")
clpsweep_target_defaults(cli_test)
add_dependencies(cli_test clpsweep)
gtest_discover_tests(cli_test)

# `clpsweep run` on a pseudo-terminal: the progress bar and Ctrl-C.
add_test(NAME terminal COMMAND ${CLPSWEEP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/terminal_test.py
  $<TARGET_FILE:clpsweep>)
set_tests_properties(terminal PROPERTIES TIMEOUT 300)

# The bash completion file, driven as bash drives it.
add_test(NAME completion COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/completion_test.sh
  ${PROJECT_SOURCE_DIR}/client/clpsweep.bash-completion $<TARGET_FILE:clpsweep>)

add_executable(service_test service_test.cc)
target_link_libraries(service_test PRIVATE clpsweep_cli clpsweep_server clpsweep_wire SQLite::SQLite3
  GTest::gtest_main)
target_compile_definitions(service_test PRIVATE
  CLPSWEEP_SERVER_BIN="$<TARGET_FILE:clpsweep-server>"
  CLPSWEEP_WORKER_BIN="$<TARGET_FILE:clpsweep-worker>"
  CLPSWEEP_CLIENT_BIN="$<TARGET_FILE:clpsweep>")
clpsweep_target_defaults(service_test)
add_dependencies(service_test clpsweep-server clpsweep-worker clpsweep)
gtest_discover_tests(service_test PROPERTIES TIMEOUT 300)
add_subdirectory(deploy)
add_subdirectory(fuzz)

# The load test: many clients query and watch while workers upload. CTest
# runs a small one; `build/tests/clpsweep_load` alone runs the full size
# (docs/BENCHMARKS.md).
add_executable(clpsweep_load load_test.cc)
target_link_libraries(clpsweep_load PRIVATE clpsweep_cli clpsweep_common SQLite::SQLite3
  CLI11::CLI11 absl::str_format)
target_compile_definitions(clpsweep_load PRIVATE
  CLPSWEEP_SERVER_BIN="$<TARGET_FILE:clpsweep-server>"
  CLPSWEEP_WORKER_BIN="$<TARGET_FILE:clpsweep-worker>")
clpsweep_target_defaults(clpsweep_load)
add_dependencies(clpsweep_load clpsweep-server clpsweep-worker)
add_test(NAME load COMMAND clpsweep_load --clients 8 --watchers 4 --workers 2 --points 200)
set_tests_properties(load PROPERTIES TIMEOUT 300 LABELS deploy RUN_SERIAL TRUE)

# The dashboard in a real headless Chromium (Debian's chromium; skipped, 77,
# without one), against a real coordinator, worker and `clpsweep run --ui`.
# Screenshots of every page go to build/tests/web_screenshots/.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME dashboard_browser
  COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard_test.py
    --bin ${PROJECT_BINARY_DIR} --out ${CMAKE_CURRENT_BINARY_DIR}/web_screenshots)
set_tests_properties(dashboard_browser PROPERTIES TIMEOUT 600 SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)
