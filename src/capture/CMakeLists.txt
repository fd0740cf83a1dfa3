stereodist_add_library(capture
  SRCS replay_source.cpp
  DEPS stereodist_io stereodist_base opencv_imgcodecs opencv_imgproc PkgConfig::LIBV4L2)
