# Module depthmap: rectify, SGBM with left-right check, optional WLS, depth, and the files
# behind `stereodist depthmap`.
stereodist_add_library(depthmap
  SRCS depthmap.cpp middlebury.cpp outputs.cpp score.cpp
  PUBLIC stereodist_stereo stereodist_io stereodist_base opencv_core
  PRIVATE opencv_imgproc opencv_calib3d)
# WLS filtering needs opencv-contrib's ximgproc (libopencv-contrib-dev); optional. Its headers
# at build time; the library is loaded (dlopen) when WLS is first used, not linked: it needs
# imgcodecs, which brings GDAL and ~120 libraries into every run (depthmap.cpp, LoadWls).
if(TARGET opencv_ximgproc)
  target_include_directories(stereodist_depthmap
    PRIVATE $<TARGET_PROPERTY:opencv_ximgproc,INTERFACE_INCLUDE_DIRECTORIES>)
  target_link_libraries(stereodist_depthmap PRIVATE ${CMAKE_DL_LIBS})
  target_compile_definitions(stereodist_depthmap PRIVATE STEREODIST_HAVE_XIMGPROC=1
    STEREODIST_XIMGPROC_SONAME="$<TARGET_SONAME_FILE_NAME:opencv_ximgproc>")
  message(STATUS "depthmap: WLS filtering with opencv_ximgproc")
else()
  message(STATUS "depthmap: opencv_ximgproc not found, WLS filtering disabled")
endif()
