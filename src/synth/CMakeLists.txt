# Module synth: the synthetic stereo data generator (virtual rig, ray caster, scenes).
stereodist_add_library(synth
  SRCS rig.cpp scene.cpp render.cpp textures.cpp output.cpp generate.cpp scenario.cpp
  PUBLIC stereodist_io stereodist_base Eigen3::Eigen nlohmann_json::nlohmann_json opencv_core
  PRIVATE stereodist_capture spdlog::spdlog opencv_imgproc opencv_imgcodecs opencv_calib3d
          opencv_objdetect opencv_aruco)
