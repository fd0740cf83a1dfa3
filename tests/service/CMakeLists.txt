stereodist_add_test(service_test
  SRCS http_server_test.cpp
  DEPS stereodist_service)
