# Each subcommand's dependencies are listed beside it.
stereodist_add_library(app
  SRCS cmd_run.cpp cmd_record.cpp cmd_calibrate.cpp cmd_check_calib.cpp cmd_devices.cpp
       cmd_calc.cpp cmd_depthmap.cpp
  DEPS stereodist_io stereodist_design stereodist_depthmap CLI11::CLI11)
add_executable(stereodist main.cpp)
target_link_libraries(stereodist PRIVATE stereodist_app stereodist_base CLI11::CLI11)
# Calibration commands (record, calibrate, check-calib).
target_link_libraries(stereodist_app PUBLIC stereodist_calib stereodist_capture)
# run: the face distance pipeline and the config file.
target_sources(stereodist_app PRIVATE config.cpp)
target_link_libraries(stereodist_app PUBLIC stereodist_pipeline yaml-cpp)
