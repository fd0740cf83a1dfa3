# Tests of module design (the calculator behind `stereodist calc`).
stereodist_add_test(design_calculator_test SOURCES calculator_test.cpp LIBS stereodist_design)
stereodist_add_test(design_plot_test SOURCES plot_test.cpp
  LIBS stereodist_design opencv_imgcodecs)
stereodist_add_test(design_calc_cli_test SOURCES calc_cli_test.cpp LIBS stereodist_io
  LABELS cli NEEDS_BINARY)
