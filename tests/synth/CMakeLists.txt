# Tests of module synth (the synthetic data generator and its command line).
stereodist_add_test(synth_test
  SOURCES rig_test.cpp render_test.cpp generator_test.cpp cli_test.cpp faults_test.cpp
  LIBS stereodist_synth stereodist_io opencv_objdetect opencv_calib3d opencv_imgcodecs
  NEEDS_SYNTH)
