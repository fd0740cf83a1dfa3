stereodist_add_test(cli_test SRCS cli_test.cpp DEPS stereodist_base)
add_dependencies(cli_test stereodist)
