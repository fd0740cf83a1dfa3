# Benchmarks: programs that print numbers (not tests).
add_executable(stereodist-bench-pipeline pipeline_bench.cpp)
target_link_libraries(stereodist-bench-pipeline PRIVATE stereodist_pipeline stereodist_capture
  stereodist_io stereodist_base opencv_calib3d opencv_objdetect CLI11::CLI11)
