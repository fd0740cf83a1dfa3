# Tests of module depthmap (`stereodist depthmap`).
stereodist_add_test(depthmap_test SOURCES depthmap_test.cpp LIBS stereodist_depthmap)
stereodist_add_test(depthmap_middlebury_test SOURCES middlebury_test.cpp
  LIBS stereodist_depthmap opencv_imgcodecs)
stereodist_add_test(depthmap_outputs_test SOURCES outputs_test.cpp
  LIBS stereodist_depthmap opencv_imgcodecs)
stereodist_add_test(depthmap_cli_test SOURCES depthmap_cli_test.cpp
  LIBS stereodist_depthmap opencv_imgcodecs LABELS cli TIMEOUT 240 NEEDS_BINARY NEEDS_SYNTH)
