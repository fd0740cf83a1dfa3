# Tests of module pipeline (and of `stereodist run`'s config file).
stereodist_add_test(pipeline_test
  SRCS output_test.cpp tracker_test.cpp runner_test.cpp
  DEPS stereodist_pipeline opencv_calib3d)

stereodist_add_test(run_config_test
  SRCS config_test.cpp
  DEPS stereodist_app)

# Acceptance on rendered sequences: stereodist-synth renders them once per build tree (ctest
# fixture), and the accuracy tests share them.
if(STEREODIST_BUILD_TESTS AND TARGET stereodist-synth)
  set(SYNTH_DIR ${CMAKE_CURRENT_BINARY_DIR}/synth)
  add_test(NAME synth_faces_one
    COMMAND stereodist-synth faces --out ${SYNTH_DIR}/one_face --frames 120 --faces 1 --seed 7 --force)
  add_test(NAME synth_faces_two
    COMMAND stereodist-synth faces --out ${SYNTH_DIR}/two_faces --frames 90 --faces 2 --seed 8 --force)
  set_tests_properties(synth_faces_one synth_faces_two PROPERTIES
    FIXTURES_SETUP synth_faces LABELS fixture TIMEOUT 600)

  add_executable(pipeline_accuracy_test accuracy_test.cpp)
  target_link_libraries(pipeline_accuracy_test PRIVATE stereodist_pipeline
    GTest::gtest GTest::gtest_main)
  target_compile_definitions(pipeline_accuracy_test PRIVATE
    STEREODIST_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data"
    STEREODIST_BINARY_DIR="${PROJECT_BINARY_DIR}"
    STEREODIST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(pipeline_accuracy_test DISCOVERY_TIMEOUT 60
    PROPERTIES LABELS accuracy TIMEOUT 600 FIXTURES_REQUIRED synth_faces)
endif()

# `stereodist run` end to end (the binary on the rendered session).
if(STEREODIST_BUILD_TESTS AND TARGET stereodist-synth)
  add_executable(run_cli_test run_cli_test.cpp)
  target_link_libraries(run_cli_test PRIVATE stereodist_io stereodist_base nlohmann_json::nlohmann_json
    GTest::gtest GTest::gtest_main)
  target_compile_definitions(run_cli_test PRIVATE
    STEREODIST_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data"
    STEREODIST_BINARY_DIR="${PROJECT_BINARY_DIR}"
    STEREODIST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(run_cli_test stereodist)
  gtest_discover_tests(run_cli_test DISCOVERY_TIMEOUT 60
    PROPERTIES LABELS cli TIMEOUT 300 FIXTURES_REQUIRED synth_faces)
endif()
