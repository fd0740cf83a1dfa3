stereodist_add_test(base_test
  SRCS bounded_queue_test.cpp files_test.cpp event_test.cpp output_test.cpp
  DEPS stereodist_base)
