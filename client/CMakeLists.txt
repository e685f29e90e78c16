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
add_library(clpsweep_client_files closest.cc csv.cc sweep_file.cc)
target_include_directories(clpsweep_client_files PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_client_files
  PUBLIC clpsweep_wire nlohmann_json::nlohmann_json absl::status absl::statusor
  PRIVATE clpsweep_file absl::strings)
clpsweep_target_defaults(clpsweep_client_files)

# The r_s finder's arithmetic, on its own: the dashboard (server/http_api.h)
# locates boundaries with it too.
add_library(clpsweep_refine refine.cc)
target_include_directories(clpsweep_refine PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_refine PUBLIC absl::status absl::statusor PRIVATE absl::strings)
clpsweep_target_defaults(clpsweep_refine)

# The map learner (client/map.h): pure, no RPC, so its tests need nothing else.
add_library(clpsweep_map map.cc)
target_include_directories(clpsweep_map PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_map PUBLIC absl::status absl::statusor PRIVATE absl::strings)
clpsweep_target_defaults(clpsweep_map)

# A map over a sweep's stored points (client/map_plane.h): its coarse grid,
# its plane's surface and points, and the map as JSON, with no call to a
# coordinator, so that the dashboard (server/http_api.h) draws the map that
# `clpsweep map` and `plot --kind map` draw, with the same code; and the
# surface request the commands' GetSurface sends (client/surface_request.h).
add_library(clpsweep_map_plane map_plane.cc surface_request.cc)
target_include_directories(clpsweep_map_plane PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_map_plane
  PUBLIC clpsweep_map clpsweep_wire clpsweep::engine nlohmann_json::nlohmann_json absl::status
  absl::statusor PRIVATE absl::strings)
clpsweep_target_defaults(clpsweep_map_plane)

# The commands that run the engine or query a coordinator (or, with --db, a
# database file through the store's own reads, clpsweep_results), and what
# they print, plot and refine with: no coordinator, RPC service or HTTP
# server.
add_library(clpsweep_cli
  boundaries.cc
  connection.cc
  engine_commands.cc
  figures.cc
  fit_tables.cc
  formats.cc
  gnuplot.cc
  interrupt.cc
  local_results.cc
  lyapunov_plot.cc
  map_commands.cc
  map_sweep.cc
  output.cc
  plot.cc
  point_text.cc
  ${CMAKE_CURRENT_BINARY_DIR}/presets.cc
  progress.cc
  queries.cc
  result_json.cc
  service_commands.cc
)
target_include_directories(clpsweep_cli PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_cli
  PUBLIC clpsweep::engine clpsweep_wire clpsweep_client_files clpsweep_map clpsweep_map_plane
  clpsweep_refine
  CLI11::CLI11 nlohmann_json::nlohmann_json absl::status absl::statusor
  PRIVATE clpsweep_results clpsweep_common absl::strings absl::str_format)
clpsweep_target_defaults(clpsweep_cli)
# What `clpsweep --version` prints beside the engine's version.
set_property(SOURCE cli.cc APPEND PROPERTY COMPILE_DEFINITIONS
  CLPSWEEP_VERSION="${PROJECT_VERSION}")

# `clpsweep run`: a coordinator and a worker in process, the one command
# that needs them.
add_library(clpsweep_run run_command.cc run_ui.cc)
target_link_libraries(clpsweep_run
  PUBLIC clpsweep_cli
  PRIVATE clpsweep_server clpsweep_dashboard clpsweep_worker clpsweep_common absl::strings
  absl::str_format)
clpsweep_target_defaults(clpsweep_run)

# RunCli: every command group on one command line.
add_library(clpsweep_app cli.cc)
target_link_libraries(clpsweep_app PUBLIC clpsweep_cli PRIVATE clpsweep_run)
clpsweep_target_defaults(clpsweep_app)

add_executable(clpsweep main.cc)
target_link_libraries(clpsweep PRIVATE clpsweep_app)
clpsweep_target_defaults(clpsweep)

# Installed with the program: bash completion, and a man page made from
# --help by help2man (Debian: help2man).
include(GNUInstallDirs)
install(FILES clpsweep.bash-completion
  DESTINATION ${CMAKE_INSTALL_DATADIR}/bash-completion/completions RENAME clpsweep)
find_program(CLPSWEEP_HELP2MAN help2man DOC "help2man, for the man page (Debian: help2man)")
if(CLPSWEEP_HELP2MAN)
  add_custom_command(
    OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/clpsweep.1
    COMMAND ${CLPSWEEP_HELP2MAN} --no-info --section 1
      --name "chaos in the pseudoinverse control of redundant planar arms"
      --output ${CMAKE_CURRENT_BINARY_DIR}/clpsweep.1 $<TARGET_FILE:clpsweep>
    DEPENDS clpsweep
    COMMENT "Writing the man page clpsweep.1 from clpsweep --help"
    VERBATIM)
  add_custom_target(clpsweep_man ALL DEPENDS ${CMAKE_CURRENT_BINARY_DIR}/clpsweep.1)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/clpsweep.1 DESTINATION ${CMAKE_INSTALL_MANDIR}/man1)
else()
  message(WARNING "help2man not found: no man page (apt-get install help2man)")
endif()

if(CLPSWEEP_BUILD_TESTS)
  add_executable(client_test csv_test.cc fit_tables_test.cc formats_test.cc plot_test.cc
    progress_test.cc refine_test.cc sweep_file_test.cc)
  target_link_libraries(client_test PRIVATE clpsweep_cli GTest::gtest_main)
  target_compile_definitions(client_test PRIVATE CLPSWEEP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  clpsweep_target_defaults(client_test)
  gtest_discover_tests(client_test)
  add_executable(map_test map_test.cc)
  target_link_libraries(map_test PRIVATE clpsweep_map GTest::gtest_main)
  clpsweep_target_defaults(map_test)
  gtest_discover_tests(map_test)
endif()
add_subdirectory(python)
