# Tests of module depthmap (`stereodist depthmap`).
stereodist_add_test(depthmap_test SRCS depthmap_test.cpp DEPS stereodist_depthmap)
target_include_directories(depthmap_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
stereodist_add_test(depthmap_middlebury_test SRCS middlebury_test.cpp DEPS stereodist_depthmap
  opencv_imgcodecs)
stereodist_add_test(depthmap_outputs_test SRCS outputs_test.cpp DEPS stereodist_depthmap)
target_include_directories(depthmap_outputs_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
stereodist_add_test(depthmap_cli_test SRCS depthmap_cli_test.cpp DEPS stereodist_depthmap
  LABELS cli TIMEOUT 240)
target_include_directories(depthmap_cli_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
add_dependencies(depthmap_cli_test stereodist)
if(TARGET stereodist-synth)
  add_dependencies(depthmap_cli_test stereodist-synth)
endif()
