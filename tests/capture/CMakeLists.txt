stereodist_add_test(replay_source_test
  SRCS replay_source_test.cpp
  DEPS stereodist_capture opencv_imgcodecs)
