# Module depthmap: rectify, SGBM with left-right check, optional WLS, depth, and the files
# behind `stereodist depthmap`.
stereodist_add_library(depthmap
  SRCS depthmap.cpp middlebury.cpp outputs.cpp score.cpp
  DEPS stereodist_stereo stereodist_io stereodist_base opencv_core opencv_imgproc opencv_imgcodecs
       opencv_calib3d)
# WLS filtering needs opencv-contrib's ximgproc (libopencv-contrib-dev); optional.
if(TARGET opencv_ximgproc)
  target_link_libraries(stereodist_depthmap PRIVATE opencv_ximgproc)
  target_compile_definitions(stereodist_depthmap PRIVATE STEREODIST_HAVE_XIMGPROC=1)
  message(STATUS "depthmap: WLS filtering with opencv_ximgproc")
else()
  message(STATUS "depthmap: opencv_ximgproc not found, WLS filtering disabled")
endif()
