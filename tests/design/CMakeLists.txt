# Tests of module design (the calculator behind `stereodist calc`).
stereodist_add_test(design_calculator_test SRCS calculator_test.cpp DEPS stereodist_design)
stereodist_add_test(design_plot_test SRCS plot_test.cpp DEPS stereodist_design)
target_include_directories(design_plot_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
stereodist_add_test(design_calc_cli_test SRCS calc_cli_test.cpp DEPS stereodist_io
  LABELS cli)
target_include_directories(design_calc_cli_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
add_dependencies(design_calc_cli_test stereodist)
