stereodist_add_library(capture
  SRCS replay_source.cpp
       v4l2_ioctl.cpp v4l2_capability.cpp v4l2_format.cpp v4l2_buffer.cpp v4l2_device.cpp
       v4l2_capture.cpp v4l2_camera.cpp frame_decoder.cpp frame_pool.cpp pairer.cpp
       device_list.cpp live_source.cpp
  PUBLIC stereodist_io stereodist_base opencv_core
  PRIVATE opencv_imgproc PkgConfig::LIBV4L2 Threads::Threads)
