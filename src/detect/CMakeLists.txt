# Module detect: Haar cascade face detection, tracked and staggered.
stereodist_add_library(detect
  SRCS face_detector.cpp
  PUBLIC stereodist_base opencv_core opencv_objdetect
  PRIVATE opencv_imgproc)
