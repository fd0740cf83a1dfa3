# Tests of module service: unit tests, the watchdog on the real runner, and `stereodist run`
# end to end as a service (notify socket, mosquitto broker, /metrics over HTTP).
stereodist_add_test(service_test
  SOURCES http_server_test.cpp metrics_test.cpp watchdog_test.cpp
  LIBS stereodist_service opencv_calib3d)
stereodist_add_test(service_cli_test SOURCES service_cli_test.cpp mqtt_faults_cli_test.cpp
  LIBS PkgConfig::CPP_HTTPLIB PkgConfig::LIBMOSQUITTO nlohmann_json::nlohmann_json
  LABELS cli TIMEOUT 120 NEEDS_BINARY)
