# Tests of module stereo.
stereodist_add_test(stereo_test
  SOURCES rectifier_test.cpp remap_test.cpp roi_disparity_test.cpp depth_test.cpp
          order_statistic_test.cpp simd_test.cpp face_motion_test.cpp
  LIBS stereodist_stereo stereodist_capture opencv_imgcodecs)
