# Tests that cross process or folder boundaries: the installed binaries run
# as a user would run them.
add_executable(cli_test cli_test.cc)
target_link_libraries(cli_test PRIVATE clpsweep::engine nlohmann_json::nlohmann_json
  GTest::gtest_main)
target_compile_definitions(cli_test PRIVATE CLPSWEEP_BIN="$<TARGET_FILE:clpsweep>")
clpsweep_target_defaults(cli_test)
add_dependencies(cli_test clpsweep)
gtest_discover_tests(cli_test)
