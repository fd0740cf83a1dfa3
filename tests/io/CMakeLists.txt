stereodist_add_test(io_test
  SOURCES session_test.cpp calibration_test.cpp rectification_test.cpp
  LIBS stereodist_io opencv_calib3d opencv_imgcodecs)
