# The daemon as a service: the shared HTTP server (Debian's cpp-httplib, a compiled library
# whose header must see the same CPPHTTPLIB_* switches, hence pkg-config), Prometheus metrics,
# systemd notification (libsystemd) and MQTT (libmosquitto).
pkg_check_modules(CPP_HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
pkg_check_modules(LIBSYSTEMD REQUIRED IMPORTED_TARGET GLOBAL libsystemd)
pkg_check_modules(LIBMOSQUITTO REQUIRED IMPORTED_TARGET GLOBAL libmosquitto)
stereodist_add_library(service
  SRCS http_server.cpp metrics.cpp notify.cpp mqtt.cpp service.cpp
  PUBLIC stereodist_base stereodist_capture stereodist_pipeline PkgConfig::CPP_HTTPLIB
  PRIVATE PkgConfig::LIBSYSTEMD PkgConfig::LIBMOSQUITTO nlohmann_json::nlohmann_json fmt::fmt)
