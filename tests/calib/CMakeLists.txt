# Tests of module calib.
stereodist_add_test(calib_detector_test SOURCES chessboard_detector_test.cpp
  LIBS stereodist_calib opencv_imgcodecs)
stereodist_add_test(calib_board_coverage_test SOURCES board_coverage_test.cpp
  LIBS stereodist_calib opencv_imgcodecs)
stereodist_add_test(calib_view_selector_test SOURCES view_selector_test.cpp
  LIBS stereodist_calib opencv_imgcodecs)
stereodist_add_test(calib_calibrator_test SOURCES stereo_calibrator_test.cpp
  LIBS stereodist_calib opencv_imgcodecs)
stereodist_add_test(calib_uncertainty_test SOURCES uncertainty_test.cpp LIBS stereodist_calib)
stereodist_add_test(calib_cli_test SOURCES calib_cli_test.cpp
  LIBS stereodist_calib opencv_imgcodecs LABELS cli TIMEOUT 300 NEEDS_BINARY)

# Acceptance on rendered sessions: stereodist-synth renders the chessboard session once per
# build tree (ctest fixture); the end-to-end test also uses tests/pipeline's face sequence.
if(STEREODIST_BUILD_TESTS AND TARGET stereodist-synth)
  set(CALIB_SYNTH_DIR ${CMAKE_CURRENT_BINARY_DIR}/synth)
  add_test(NAME calib_synth_chessboard
    COMMAND ${STEREODIST_FIXTURE_SYNTH} chessboard --out ${CALIB_SYNTH_DIR}/chessboard --board 9x6
            --square-mm 25 --views 30 --width 640 --height 480 --focal-px 600 --baseline-mm 60
            --noise 1.5 --jpeg-quality 85 --force)
  # The end-to-end test also needs tests/pipeline's face sequence (fixture synth_faces); one
  # fixture name per discovered test is all gtest_discover_tests passes on, so the chessboard
  # fixture requires it in turn.
  set_tests_properties(calib_synth_chessboard PROPERTIES
    FIXTURES_SETUP calib_synth FIXTURES_REQUIRED synth_faces LABELS fixture TIMEOUT 600)
  # Boards that are the same turned by 180 degrees (a third of the views turned), and ChArUco
  # boards with up to half of the board out of view.
  add_test(NAME calib_synth_chessboard97
    COMMAND ${STEREODIST_FIXTURE_SYNTH} chessboard --out ${CALIB_SYNTH_DIR}/chessboard97
            --board 9x7 --square-mm 25 --views 20 --turned-fraction 0.34 --width 640
            --height 480 --focal-px 600 --baseline-mm 60 --noise 1.5 --jpeg-quality 85 --force)
  add_test(NAME calib_synth_charuco
    COMMAND ${STEREODIST_FIXTURE_SYNTH} chessboard --out ${CALIB_SYNTH_DIR}/charuco
            --board charuco:12x9 --square-mm 25 --marker-mm 17.5 --min-visible 0.5 --views 20
            --width 640 --height 480 --focal-px 600 --baseline-mm 60 --noise 1.5
            --jpeg-quality 85 --force)
  set_tests_properties(calib_synth_chessboard97 calib_synth_charuco PROPERTIES
    FIXTURES_SETUP calib_synth LABELS fixture TIMEOUT 600)
  stereodist_add_test(calib_synth_test SOURCES calib_synth_test.cpp
    LIBS stereodist_io stereodist_base nlohmann_json::nlohmann_json
    LABELS accuracy TIMEOUT 600 FIXTURES calib_synth NEEDS_BINARY)

  # The calibration's own uncertainty end to end: eight rigs (seeds, baselines and focal
  # lengths), each with a dozen board views to calibrate from and a face sequence.
  set(SIGMA_FIXTURES "")
  set(SIGMA_BASELINES 60 50 70 60 55 65 60 75)
  set(SIGMA_FOCALS 600 600 560 640 600 580 620 600)
  foreach(i RANGE 7)
    math(EXPR seed "41 + ${i}")
    list(GET SIGMA_BASELINES ${i} baseline)
    list(GET SIGMA_FOCALS ${i} focal)
    set(rig ${CALIB_SYNTH_DIR}/sigma_rig${seed})
    add_test(NAME calib_sigma_board${seed}
      COMMAND ${STEREODIST_FIXTURE_SYNTH} chessboard --out ${rig}/board --views 12 --seed ${seed}
              --baseline-mm ${baseline} --focal-px ${focal} --noise 1.5 --jpeg-quality 85 --force)
    add_test(NAME calib_sigma_faces${seed}
      COMMAND ${STEREODIST_FIXTURE_SYNTH} faces --out ${rig}/faces --frames 60 --faces 1
              --seed ${seed} --baseline-mm ${baseline} --focal-px ${focal} --force)
    list(APPEND SIGMA_FIXTURES calib_sigma_board${seed} calib_sigma_faces${seed})
  endforeach()
  set_tests_properties(${SIGMA_FIXTURES} PROPERTIES
    FIXTURES_SETUP calib_sigma LABELS fixture TIMEOUT 600)
  stereodist_add_test(calib_sigma_test SOURCES calib_sigma_test.cpp
    LIBS stereodist_calib stereodist_pipeline
    LABELS accuracy TIMEOUT 600 FIXTURES calib_sigma NEEDS_BINARY)
endif()
