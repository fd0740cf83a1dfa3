stereodist_add_library(base
  SRCS result.cpp unique_fd.cpp event.cpp files.cpp logging.cpp output.cpp quantiles.cpp
    thread_name.cpp
  PUBLIC spdlog::spdlog Threads::Threads)
