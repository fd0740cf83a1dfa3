cmake_minimum_required(VERSION 3.25)
project(stereodist VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(STEREODIST_WERROR "Treat warnings as errors" OFF)
option(STEREODIST_BUILD_TESTS "Build the tests" ON)
set(STEREODIST_SANITIZE "" CACHE STRING "address|undefined|thread or empty")

add_compile_options(-Wall -Wextra -Wpedantic)
# GCC fuses a * b + c into one rounding where the target has FMA (arm64 always; x86-64's
# baseline has none): unfused, an arm64 build computes the same bits as an x86-64 one.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(aarch64|arm64|ARM64)$")
  add_compile_options(-ffp-contract=off)
endif()
if(STEREODIST_WERROR)
  add_compile_options(-Werror)
endif()
if(STEREODIST_SANITIZE)
  add_compile_options(-fsanitize=${STEREODIST_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${STEREODIST_SANITIZE})
  # Undefined behaviour ends the process (and so fails the test) instead of being printed.
  if(STEREODIST_SANITIZE MATCHES "undefined")
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
endif()
# libFuzzer targets in tests/fuzz (clang only, tools/fuzz.sh); without it tests/fuzz builds a
# corpus replay driver instead.
option(STEREODIST_FUZZ "Build the libFuzzer targets (clang)" OFF)
if(STEREODIST_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d objdetect features2d aruco)
find_package(OpenCV 4 QUIET OPTIONAL_COMPONENTS ximgproc)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(spdlog REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBV4L2 REQUIRED IMPORTED_TARGET libv4l2)

# Under the sanitizers every program runs OpenCV's parallel loops serially (tests/sanitizers/
# opencv_serial.cpp says why); linked into each target defined below.
if(STEREODIST_SANITIZE)
  add_library(stereodist_sanitizer_opencv_serial OBJECT tests/sanitizers/opencv_serial.cpp)
  target_link_libraries(stereodist_sanitizer_opencv_serial PRIVATE opencv_core)
  link_libraries(stereodist_sanitizer_opencv_serial)
endif()

# The stereodist-synth that renders the tests' fixture sequences (ctest FIXTURES_SETUP): this
# build's, or a path to another build's. tools/test.sh --sanitize passes the normal build's:
# rendering the 120-frame sequences under ASan takes many minutes and checks nothing that the
# generator's own tests (synth_test, run under the sanitizers) do not.
set(STEREODIST_FIXTURE_SYNTH "stereodist-synth" CACHE STRING
  "stereodist-synth target or program that renders the test fixtures")

# Where opencv-data puts the Haar cascades on Debian.
set(STEREODIST_CASCADE_DIR "/usr/share/opencv4/haarcascades" CACHE PATH "Haar cascade folder")

# stereodist_add_library(NAME SRCS ... [PUBLIC ...] [PRIVATE ...]): one static library per
# module. PUBLIC: what its headers need (users get it too); PRIVATE: what only its .cpp files use.
function(stereodist_add_library name)
  cmake_parse_arguments(ARG "" "" "SRCS;PUBLIC;PRIVATE" ${ARGN})
  if(ARG_UNPARSED_ARGUMENTS)
    message(FATAL_ERROR "stereodist_add_library(${name}): unknown ${ARG_UNPARSED_ARGUMENTS}")
  endif()
  add_library(stereodist_${name} STATIC ${ARG_SRCS})
  target_include_directories(stereodist_${name} PUBLIC ${PROJECT_SOURCE_DIR}/include)
  target_link_libraries(stereodist_${name} PUBLIC ${ARG_PUBLIC} PRIVATE ${ARG_PRIVATE})
  target_compile_definitions(stereodist_${name} PRIVATE
    STEREODIST_CASCADE_DIR="${STEREODIST_CASCADE_DIR}"
    STEREODIST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endfunction()

# stereodist_add_test(NAME SOURCES ... [LIBS ...] [LABELS ...] [TIMEOUT s] [FIXTURES name]
#                     [NEEDS_BINARY] [NEEDS_SYNTH] [SERIAL] [OWN_MAIN]): one GoogleTest binary,
# linked with the test support library (tests/support), each case a ctest test.
# LABELS: unit (default), cli, accuracy, vivid; a unit test's program is built by target
# stereodist_unit_tests. TIMEOUT: seconds per case natively (default 300; times
# STEREODIST_TEST_TIMEOUT_FACTOR).
# FIXTURES: the ctest fixture every case requires (one name: gtest_discover_tests passes a
# property's value on as one word). NEEDS_BINARY / NEEDS_SYNTH: the cases run the stereodist /
# stereodist-synth program, built first. SERIAL: nothing else runs beside a case (a test that
# times out or measures CPU on a loaded host). OWN_MAIN: the sources hold main().
function(stereodist_add_test name)
  if(NOT STEREODIST_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "NEEDS_BINARY;NEEDS_SYNTH;SERIAL;OWN_MAIN" "TIMEOUT;FIXTURES"
    "SOURCES;LIBS;LABELS" ${ARGN})
  if(ARG_UNPARSED_ARGUMENTS OR NOT ARG_SOURCES)
    message(FATAL_ERROR "stereodist_add_test(${name}): SOURCES needed; unknown: ${ARG_UNPARSED_ARGUMENTS}")
  endif()
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  math(EXPR ARG_TIMEOUT "${ARG_TIMEOUT} * ${STEREODIST_TEST_TIMEOUT_FACTOR}")
  if(NOT ARG_LABELS)
    set(ARG_LABELS unit)
  endif()
  add_executable(${name} ${ARG_SOURCES})
  if("unit" IN_LIST ARG_LABELS)
    add_dependencies(stereodist_unit_tests ${name})
  endif()
  set(main GTest::gtest_main)
  if(ARG_OWN_MAIN)
    set(main)
  endif()
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} stereodist_testing GTest::gtest GTest::gmock
                                        ${main})
  if(ARG_NEEDS_BINARY)
    add_dependencies(${name} stereodist)
  endif()
  if(ARG_NEEDS_SYNTH)
    add_dependencies(${name} stereodist-synth)
  endif()
  set(properties LABELS "${ARG_LABELS}" TIMEOUT "${ARG_TIMEOUT}")
  if(ARG_FIXTURES)
    list(APPEND properties FIXTURES_REQUIRED "${ARG_FIXTURES}")
  endif()
  if(ARG_SERIAL)
    list(APPEND properties RUN_SERIAL TRUE)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES ${properties})
endfunction()

if(STEREODIST_BUILD_TESTS)
  find_package(GTest REQUIRED)
  include(GoogleTest)
  enable_testing()
  # Every program that holds `ctest -L unit` tests (a cross build builds and runs only these).
  add_custom_target(stereodist_unit_tests)
endif()
# The tests' ctest timeouts and the timing bounds of a few tests (test_process.h TimeFactor)
# are this many times the native ones: a cross build's tests run under qemu-user, many times
# slower (packaging/toolchain-arm64.cmake sets it).
if(NOT STEREODIST_TEST_TIMEOUT_FACTOR)
  set(STEREODIST_TEST_TIMEOUT_FACTOR 1)
endif()

add_subdirectory(src)
add_subdirectory(tests/support)  # also used by the benchmarks in tools/bench
add_subdirectory(tools)
add_subdirectory(packaging)  # install rules and the .deb (tools/package.sh)
if(STEREODIST_BUILD_TESTS)
  add_subdirectory(tests)
endif()
