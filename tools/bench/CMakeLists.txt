# Benchmarks: programs that print numbers (not tests).
add_executable(stereodist-bench-pipeline pipeline_bench.cpp)
target_link_libraries(stereodist-bench-pipeline PRIVATE stereodist_pipeline stereodist_capture
  stereodist_io stereodist_base opencv_calib3d opencv_objdetect CLI11::CLI11)

# --- capture benchmark (module capture) ---
add_executable(stereodist-bench-capture capture_bench.cpp)
target_link_libraries(stereodist-bench-capture PRIVATE stereodist_capture stereodist_base
  opencv_imgcodecs opencv_imgproc CLI11::CLI11)
# --- end capture benchmark ---

# --- per-pair benchmark, MJPEG bytes to the output line ---
add_executable(stereodist-bench-pair pair_bench.cpp)
target_link_libraries(stereodist-bench-pair PRIVATE stereodist_pipeline stereodist_capture stereodist_io
  stereodist_base stereodist_counting_allocator opencv_calib3d opencv_objdetect opencv_imgcodecs
  opencv_imgproc CLI11::CLI11)
# --- end per-pair benchmark ---

# --- depth map benchmark: Middlebury scores beside OpenCV's sample SGBM ---
add_executable(stereodist-bench-depthmap depthmap_bench.cpp)
target_link_libraries(stereodist-bench-depthmap PRIVATE stereodist_depthmap stereodist_base
  opencv_imgcodecs CLI11::CLI11)
target_compile_definitions(stereodist-bench-depthmap PRIVATE
  STEREODIST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# --- end depth map benchmark ---

# --- error terms: each face's disparity error split into what its sigma models ---
add_executable(stereodist-error-terms error_terms.cpp)
target_link_libraries(stereodist-error-terms PRIVATE stereodist_pipeline stereodist_capture
  stereodist_io stereodist_base CLI11::CLI11)
# --- end error terms ---

# --- full search: faces found and CPU with and without the shrunk coarse levels ---
add_executable(stereodist-bench-full-search full_search_bench.cpp)
target_link_libraries(stereodist-bench-full-search PRIVATE stereodist_detect opencv_imgcodecs
  opencv_imgproc opencv_objdetect CLI11::CLI11)
target_compile_definitions(stereodist-bench-full-search PRIVATE
  STEREODIST_CASCADE_DIR="${STEREODIST_CASCADE_DIR}"
  STEREODIST_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
# --- end full search ---

# --- HTTP load and abuse against the running daemon (tools/http_load.sh) ---
add_executable(stereodist-http-load http_load.cpp)
target_link_libraries(stereodist-http-load PRIVATE stereodist_testing stereodist_base
  PkgConfig::CPP_HTTPLIB spdlog::spdlog CLI11::CLI11)
# --- end HTTP load ---

# --- calibration: `calibrate` on 30 pairs and the detection rate `record --calibration` keeps ---
add_executable(stereodist-bench-calib EXCLUDE_FROM_ALL calib_bench.cpp)
target_link_libraries(stereodist-bench-calib PRIVATE stereodist_calib stereodist_testing
  opencv_imgcodecs)
# --- end calibration ---
