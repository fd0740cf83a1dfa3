# Module calib: chessboard detection, view selection and coverage for recording, stereo
# calibration and its report.
stereodist_add_library(calib
  SRCS board.cpp charuco_detector.cpp chessboard_detector.cpp collect.cpp coverage.cpp
       epipolar.cpp report.cpp stereo_calibrator.cpp uncertainty.cpp view_selector.cpp
  PUBLIC stereodist_capture stereodist_io stereodist_base opencv_core nlohmann_json::nlohmann_json
  PRIVATE stereodist_stereo opencv_imgproc opencv_calib3d opencv_video opencv_aruco fmt::fmt)
