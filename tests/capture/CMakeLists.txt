stereodist_add_test(replay_source_test
  SRCS replay_source_test.cpp
  DEPS stereodist_capture opencv_imgcodecs)
stereodist_add_test(pairer_test SRCS pairer_test.cpp DEPS stereodist_capture)
stereodist_add_test(v4l2_format_test SRCS v4l2_format_test.cpp DEPS stereodist_capture)
stereodist_add_test(frame_decoder_test SRCS frame_decoder_test.cpp DEPS stereodist_capture)
stereodist_add_test(frame_pool_test SRCS frame_pool_test.cpp DEPS stereodist_capture)
stereodist_add_test(image_codec_test SRCS image_codec_test.cpp DEPS stereodist_capture)
find_package(JPEG REQUIRED)  # the test encodes with chosen subsampling through libjpeg
stereodist_add_test(jpeg_decoder_test SRCS jpeg_decoder_test.cpp
  DEPS stereodist_capture opencv_imgcodecs opencv_imgproc JPEG::JPEG)
stereodist_add_test(live_source_test SRCS live_source_test.cpp DEPS stereodist_capture)
stereodist_add_test(source_options_test SRCS source_options_test.cpp DEPS stereodist_app)

# Real-driver tests (label vivid): one VM boot (the fixture vivid_vm_batch) runs vivid_test
# inside qemu against the vivid driver; each vivid_test case on the host then reports the
# verdict its twin had in the VM, or skips with the reason when the VM cannot run here.
if(STEREODIST_BUILD_TESTS)
  add_executable(vivid_test vivid_test.cpp)
  target_link_libraries(vivid_test PRIVATE stereodist_capture stereodist_io opencv_imgcodecs
                        GTest::gtest)
  target_include_directories(vivid_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_compile_definitions(vivid_test PRIVATE
    STEREODIST_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data"
    STEREODIST_BINARY_DIR="${PROJECT_BINARY_DIR}"
    STEREODIST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_test(NAME vivid_vm_batch
    COMMAND ${PROJECT_SOURCE_DIR}/tools/vivid/run_vivid_tests.sh ${PROJECT_BINARY_DIR})
  set_tests_properties(vivid_vm_batch PROPERTIES
    FIXTURES_SETUP vivid_vm LABELS vivid SKIP_RETURN_CODE 77 TIMEOUT 420)
  gtest_discover_tests(vivid_test DISCOVERY_TIMEOUT 60
    PROPERTIES LABELS vivid FIXTURES_REQUIRED vivid_vm TIMEOUT 60)
endif()
