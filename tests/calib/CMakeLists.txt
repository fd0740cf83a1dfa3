# Tests of module calib.
stereodist_add_test(calib_detector_test SRCS chessboard_detector_test.cpp DEPS stereodist_calib)
