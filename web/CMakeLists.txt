# The dashboard's files, compiled in (as client/ does with the presets):
# every page, script and style of web/ and the vendored uPlot build
# (web/vendor/, pinned by web/package-lock.json). CMake configures again
# when one of them changes.
file(GLOB CLPSWEEP_WEB_FILES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/*.html ${CMAKE_CURRENT_SOURCE_DIR}/*.js
  ${CMAKE_CURRENT_SOURCE_DIR}/*.css ${CMAKE_CURRENT_SOURCE_DIR}/vendor/*.js
  ${CMAKE_CURRENT_SOURCE_DIR}/vendor/*.css)
set(CLPSWEEP_WEB_ARRAYS "")
set(CLPSWEEP_WEB_ENTRIES "")
set(web_index 0)
foreach(web_file ${CLPSWEEP_WEB_FILES})
  get_filename_component(web_name ${web_file} NAME)
  get_filename_component(web_ext ${web_file} LAST_EXT)
  if(web_ext STREQUAL ".html")
    set(web_type "text/html; charset=utf-8")
  elseif(web_ext STREQUAL ".js")
    set(web_type "text/javascript; charset=utf-8")
  else()
    set(web_type "text/css; charset=utf-8")
  endif()
  # As bytes, not a string literal: no delimiter or escape can clash.
  file(READ ${web_file} web_hex HEX)
  string(LENGTH "${web_hex}" web_hex_length)
  math(EXPR web_size "${web_hex_length} / 2")
  string(REGEX REPLACE "([0-9a-f][0-9a-f])" "'\\\\x\\1'," web_bytes "${web_hex}")
  string(APPEND CLPSWEEP_WEB_ARRAYS "const char kFile${web_index}[] = {${web_bytes}};\n")
  string(APPEND CLPSWEEP_WEB_ENTRIES
    "    {\"${web_name}\", \"${web_type}\", std::string_view(kFile${web_index}, ${web_size})},\n")
  math(EXPR web_index "${web_index} + 1")
endforeach()
configure_file(assets.cc.in ${CMAKE_CURRENT_BINARY_DIR}/assets.cc @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CLPSWEEP_WEB_FILES})

add_library(clpsweep_web ${CMAKE_CURRENT_BINARY_DIR}/assets.cc)
target_include_directories(clpsweep_web PUBLIC ${PROJECT_SOURCE_DIR})
clpsweep_target_defaults(clpsweep_web)
