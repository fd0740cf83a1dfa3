stereodist_add_library(capture
  SRCS replay_source.cpp
       v4l2_ioctl.cpp v4l2_capability.cpp v4l2_format.cpp v4l2_buffer.cpp v4l2_device.cpp
       v4l2_capture.cpp v4l2_camera.cpp jpeg_decoder.cpp frame_decoder.cpp frame_pool.cpp pairer.cpp
       device_list.cpp live_source.cpp image_codec.cpp
  PUBLIC stereodist_io stereodist_base opencv_core
  PRIVATE opencv_imgproc PkgConfig::LIBV4L2 Threads::Threads)
# MJPEG through libjpeg-turbo's libjpeg API (Debian libjpeg62-turbo-dev); only the decoder's
# .cpp includes jpeglib.h.
find_package(JPEG REQUIRED)
target_link_libraries(stereodist_capture PRIVATE JPEG::JPEG)
# Still images (image_codec.cpp): PNG through libpng (Debian libpng-dev), not OpenCV's
# imgcodecs, which brings GDAL and ~120 more libraries into every run.
find_package(PNG REQUIRED)
target_link_libraries(stereodist_capture PRIVATE PNG::PNG)
