# Module design: the stereo design calculator behind `stereodist calc`, and its plot.
stereodist_add_library(design
  SRCS calculator.cpp plot.cpp
  DEPS stereodist_io stereodist_base nlohmann_json::nlohmann_json opencv_core
       opencv_imgproc)
