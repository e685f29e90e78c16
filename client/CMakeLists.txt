# The command-line client. Its commands live in a library so that the tests
# can drive them in-process; main.cc only hands argv over.
# The presets are compiled in; CMake re-runs when one of them changes.
file(GLOB CLPSWEEP_PRESET_FILES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/presets/*.json)
set(CLPSWEEP_PRESET_ENTRIES "")
foreach(preset_file ${CLPSWEEP_PRESET_FILES})
  get_filename_component(preset_name ${preset_file} NAME)
  string(REGEX REPLACE "\\.json$" "" preset_name ${preset_name})
  file(READ ${preset_file} preset_text)
  string(APPEND CLPSWEEP_PRESET_ENTRIES
    "      {\"${preset_name}\", R\"clpsweep(${preset_text})clpsweep\"},\n")
endforeach()
configure_file(presets.cc.in ${CMAKE_CURRENT_BINARY_DIR}/presets.cc @ONLY)
# An edit to a preset (not only a new one) makes the next build configure again.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CLPSWEEP_PRESET_FILES})

# The file formats the client reads and writes (sweep files, two-column
# CSV), on their own so that the fuzz targets need nothing else.
add_library(clpsweep_client_files csv.cc sweep_file.cc)
target_include_directories(clpsweep_client_files PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_client_files
  PUBLIC clpsweep_wire nlohmann_json::nlohmann_json absl::status absl::statusor
  PRIVATE absl::strings)
clpsweep_target_defaults(clpsweep_client_files)

# The r_s finder's arithmetic, on its own: the dashboard (server/http_api.h)
# locates boundaries with it too.
add_library(clpsweep_refine refine.cc)
target_include_directories(clpsweep_refine PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_refine PUBLIC absl::status absl::statusor PRIVATE absl::strings)
clpsweep_target_defaults(clpsweep_refine)

add_library(clpsweep_cli
  boundaries.cc
  cli.cc
  connection.cc
  engine_commands.cc
  figures.cc
  fit_tables.cc
  gnuplot.cc
  output.cc
  plot.cc
  ${CMAKE_CURRENT_BINARY_DIR}/presets.cc
  progress.cc
  queries.cc
  result_json.cc
  run_ui.cc
  service_commands.cc
)
target_include_directories(clpsweep_cli PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_cli
  PUBLIC clpsweep::engine clpsweep_wire clpsweep_client_files clpsweep_refine CLI11::CLI11
  nlohmann_json::nlohmann_json absl::status absl::statusor
  PRIVATE clpsweep_server clpsweep_dashboard clpsweep_worker clpsweep_common absl::strings
  absl::str_format)
clpsweep_target_defaults(clpsweep_cli)

add_executable(clpsweep main.cc)
target_link_libraries(clpsweep PRIVATE clpsweep_cli)
clpsweep_target_defaults(clpsweep)

if(CLPSWEEP_BUILD_TESTS)
  add_executable(client_test csv_test.cc fit_tables_test.cc plot_test.cc progress_test.cc refine_test.cc
    sweep_file_test.cc)
  target_link_libraries(client_test PRIVATE clpsweep_cli GTest::gtest_main)
  target_compile_definitions(client_test PRIVATE CLPSWEEP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  clpsweep_target_defaults(client_test)
  gtest_discover_tests(client_test)
endif()
add_subdirectory(python)
