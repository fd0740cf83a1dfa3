stereodist_add_library(io
  SRCS session.cpp calibration.cpp rectification.cpp pfm.cpp
  PUBLIC stereodist_base nlohmann_json::nlohmann_json opencv_core
  PRIVATE opencv_calib3d yaml-cpp)
