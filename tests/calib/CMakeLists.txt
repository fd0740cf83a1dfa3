# Tests of module calib.
stereodist_add_test(calib_detector_test SRCS chessboard_detector_test.cpp DEPS stereodist_calib)
stereodist_add_test(calib_board_coverage_test SRCS board_coverage_test.cpp DEPS stereodist_calib)
stereodist_add_test(calib_view_selector_test SRCS view_selector_test.cpp DEPS stereodist_calib)
stereodist_add_test(calib_calibrator_test SRCS stereo_calibrator_test.cpp DEPS stereodist_calib)
stereodist_add_test(calib_cli_test SRCS calib_cli_test.cpp DEPS stereodist_calib
  LABELS cli TIMEOUT 300)
add_dependencies(calib_cli_test stereodist)
