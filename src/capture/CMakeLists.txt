stereodist_add_library(capture
  SRCS replay_source.cpp
       v4l2_ioctl.cpp v4l2_capability.cpp v4l2_format.cpp v4l2_buffer.cpp v4l2_device.cpp
       v4l2_capture.cpp v4l2_camera.cpp jpeg_decoder.cpp frame_decoder.cpp frame_pool.cpp pairer.cpp
       device_list.cpp live_source.cpp
  DEPS stereodist_io stereodist_base opencv_imgcodecs opencv_imgproc PkgConfig::LIBV4L2
       Threads::Threads)
# MJPEG through libjpeg-turbo's libjpeg API (Debian libjpeg62-turbo-dev); only the decoder's
# .cpp includes jpeglib.h.
find_package(JPEG REQUIRED)
target_link_libraries(stereodist_capture PRIVATE JPEG::JPEG)
