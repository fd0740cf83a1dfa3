stereodist_add_test(base_test
  SOURCES bounded_queue_test.cpp files_test.cpp event_test.cpp output_test.cpp result_test.cpp
          quantiles_test.cpp
  LIBS stereodist_base)
# StopEvent.WorksWithoutAnEventfd leaves no free descriptor, which UBSan's vptr check needs
# (it probes memory through a pipe): the test knows when it runs under UBSan.
if(STEREODIST_SANITIZE MATCHES "undefined")
  target_compile_definitions(base_test PRIVATE STEREODIST_UBSAN=1)
endif()
