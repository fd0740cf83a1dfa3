# The subcommands, the shared source selection and the config file.
stereodist_add_library(app
  SRCS cmd_run.cpp cmd_record.cpp cmd_calibrate.cpp cmd_check_calib.cpp cmd_devices.cpp
       cmd_calc.cpp cmd_depthmap.cpp source_options.cpp config.cpp run_service.cpp output_checks.cpp
  PUBLIC stereodist_capture stereodist_pipeline stereodist_service stereodist_web CLI11::CLI11
  PRIVATE stereodist_io stereodist_calib stereodist_design stereodist_depthmap yaml-cpp)
add_executable(stereodist main.cpp)
target_link_libraries(stereodist PRIVATE stereodist_app stereodist_base CLI11::CLI11)
