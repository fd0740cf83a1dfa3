# Module io: the recording format, the calibration file, and the still-image codecs (below
# capture, so that what writes or reads images needs no frame source for them).
stereodist_add_library(io
  SRCS session.cpp calibration.cpp rectification.cpp pfm.cpp image_codec.cpp jpeg_decoder.cpp
  PUBLIC stereodist_base nlohmann_json::nlohmann_json opencv_core
  PRIVATE opencv_calib3d yaml-cpp)
# JPEG through libjpeg-turbo's libjpeg API (Debian libjpeg62-turbo-dev), PNG through libpng
# (Debian libpng-dev), not OpenCV's imgcodecs, which brings GDAL and ~120 more libraries into
# every run. Only jpeg_decoder.cpp and image_codec.cpp include their headers.
find_package(JPEG REQUIRED)
find_package(PNG REQUIRED)
target_link_libraries(stereodist_io PRIVATE JPEG::JPEG PNG::PNG)
