# Module design: the stereo design calculator behind `stereodist calc`, and its plot.
stereodist_add_library(design
  SRCS calculator.cpp plot.cpp
  PUBLIC stereodist_io stereodist_base nlohmann_json::nlohmann_json
  PRIVATE opencv_core opencv_imgproc fmt::fmt)
