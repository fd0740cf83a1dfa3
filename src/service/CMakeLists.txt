# The daemon as a service: the shared HTTP server (Debian's cpp-httplib, a compiled library
# whose header must see the same CPPHTTPLIB_* switches, hence pkg-config).
pkg_check_modules(CPP_HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
stereodist_add_library(service
  SRCS http_server.cpp
  DEPS stereodist_base PkgConfig::CPP_HTTPLIB)
