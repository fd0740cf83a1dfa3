stereodist_add_test(replay_source_test SOURCES replay_source_test.cpp
  LIBS stereodist_capture opencv_imgcodecs)
stereodist_add_test(pairer_test SOURCES pairer_test.cpp LIBS stereodist_capture)
stereodist_add_test(v4l2_format_test SOURCES v4l2_format_test.cpp LIBS stereodist_capture)
stereodist_add_test(frame_decoder_test SOURCES frame_decoder_test.cpp
  LIBS stereodist_capture opencv_imgcodecs)
stereodist_add_test(frame_pool_test SOURCES frame_pool_test.cpp LIBS stereodist_capture)
stereodist_add_test(image_codec_test SOURCES image_codec_test.cpp
  LIBS stereodist_capture opencv_imgcodecs)
find_package(JPEG REQUIRED)  # the test encodes with chosen subsampling through libjpeg
stereodist_add_test(jpeg_decoder_test SOURCES jpeg_decoder_test.cpp
  LIBS stereodist_capture opencv_imgcodecs opencv_imgproc JPEG::JPEG)
stereodist_add_test(live_source_test SOURCES live_source_test.cpp LIBS stereodist_capture)

# Real-driver tests (label vivid): one VM boot (the fixture vivid_vm_batch) runs vivid_test
# inside qemu against the vivid driver; each vivid_test case on the host then reports the
# verdict its twin had in the VM, or skips with the reason when the VM cannot run here.
stereodist_add_test(vivid_test SOURCES vivid_test.cpp
  LIBS stereodist_capture stereodist_io opencv_imgcodecs
  LABELS vivid TIMEOUT 60 FIXTURES vivid_vm OWN_MAIN)
if(STEREODIST_BUILD_TESTS)
  add_test(NAME vivid_vm_batch
    COMMAND ${PROJECT_SOURCE_DIR}/tools/vivid/run_vivid_tests.sh ${PROJECT_BINARY_DIR})
  set_tests_properties(vivid_vm_batch PROPERTIES
    FIXTURES_SETUP vivid_vm LABELS vivid SKIP_RETURN_CODE 77 TIMEOUT 420)
endif()
