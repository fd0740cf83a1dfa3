# Fuzz targets (tools/fuzz.sh): one LLVMFuzzerTestOneInput per reader. With STEREODIST_FUZZ
# (clang) each is a libFuzzer binary; otherwise each is linked with replay_main.cpp. Either way
# the ctest fuzz_replay_<name> runs it once over tests/fuzz/corpus/<name> (seeds and fixed
# findings) as a regression test.

# stereodist_add_fuzz_target(NAME DEPS ...): NAME_fuzz.cpp -> fuzz_NAME, test fuzz_replay_NAME.
function(stereodist_add_fuzz_target name)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  if(STEREODIST_FUZZ)
    add_executable(fuzz_${name} ${name}_fuzz.cpp)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    set(replay_args -runs=0)
  else()
    add_executable(fuzz_${name} ${name}_fuzz.cpp replay_main.cpp)
    set(replay_args)
  endif()
  target_link_libraries(fuzz_${name} PRIVATE ${ARG_DEPS})
  add_test(NAME fuzz_replay_${name}
    COMMAND fuzz_${name} ${replay_args} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  math(EXPR timeout "60 * ${STEREODIST_TEST_TIMEOUT_FACTOR}")
  set_tests_properties(fuzz_replay_${name} PROPERTIES LABELS unit TIMEOUT ${timeout})
  add_dependencies(stereodist_unit_tests fuzz_${name})
endfunction()

stereodist_add_fuzz_target(index DEPS stereodist_io)
stereodist_add_fuzz_target(manifest DEPS stereodist_io nlohmann_json::nlohmann_json)
stereodist_add_fuzz_target(calibration DEPS stereodist_io)
stereodist_add_fuzz_target(config DEPS stereodist_app)
stereodist_add_fuzz_target(frame_decoder DEPS stereodist_capture)
stereodist_add_fuzz_target(ply DEPS stereodist_depthmap)
stereodist_add_fuzz_target(pfm DEPS stereodist_depthmap)
