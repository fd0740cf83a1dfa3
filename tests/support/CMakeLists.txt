# The test support library: running programs, scratch folders, files, recorded sessions, the
# rendered fixture sessions and the options `stereodist run` uses (header synth_eval.h). Tests
# include its headers by name ("test_process.h").
add_library(stereodist_testing STATIC test_util.cpp test_process.cpp session_builder.cpp)
target_include_directories(stereodist_testing PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}
                                                     ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(stereodist_testing PUBLIC stereodist_io PRIVATE stereodist_base)
# Where the tests find their data, this build's programs and the source tree.
target_compile_definitions(stereodist_testing PUBLIC
  STEREODIST_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data"
  STEREODIST_BINARY_DIR="${PROJECT_BINARY_DIR}"
  STEREODIST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# A cross build's programs run behind its emulator, slower by the timeout factor
# (test_process.h: ProgramCommand, TimeFactor).
list(JOIN CMAKE_CROSSCOMPILING_EMULATOR " " emulator)
target_compile_definitions(stereodist_testing PRIVATE STEREODIST_TEST_EMULATOR="${emulator}"
  STEREODIST_TEST_TIMEOUT_FACTOR=${STEREODIST_TEST_TIMEOUT_FACTOR})

# Counts every malloc-family call (counting_allocator.h); an object library, since it replaces
# malloc for the whole program that links it.
add_library(stereodist_counting_allocator OBJECT counting_allocator.cpp)
target_include_directories(stereodist_counting_allocator PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
