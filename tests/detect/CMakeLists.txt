# Tests of module detect.
stereodist_add_test(detect_test SOURCES face_detector_test.cpp
  LIBS stereodist_detect opencv_imgcodecs opencv_objdetect)
target_compile_definitions(detect_test PRIVATE STEREODIST_CASCADE_DIR="${STEREODIST_CASCADE_DIR}")
