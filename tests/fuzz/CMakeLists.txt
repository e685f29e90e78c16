# Fuzz targets: each a LLVMFuzzerTestOneInput over one input format a peer
# or a user controls. In the normal build each is linked with replay_main.cc
# into a program that runs its committed corpus (corpus/TARGET/), which
# ctest runs; with -DCLPSWEEP_FUZZ=ON (clang, scripts/fuzz.sh) they are
# linked with libFuzzer instead, to search for new inputs.
function(clpsweep_fuzz_target name)
  if(CLPSWEEP_FUZZ)
    add_executable(${name} ${name}.cc)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${name} ${name}.cc replay_main.cc)
    add_test(NAME ${name}_corpus
      COMMAND ${name} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
    set_tests_properties(${name}_corpus PROPERTIES TIMEOUT 120)
  endif()
  target_link_libraries(${name} PRIVATE ${ARGN})
  clpsweep_target_defaults(${name})
endfunction()

clpsweep_fuzz_target(fuzz_sweep_file clpsweep_client_files protobuf::libprotobuf)
clpsweep_fuzz_target(fuzz_convert clpsweep_wire clpsweep::engine)
clpsweep_fuzz_target(fuzz_csv clpsweep_client_files)
