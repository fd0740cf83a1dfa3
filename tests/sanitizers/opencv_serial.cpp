// Linked into every program of a sanitizer build (STEREODIST_SANITIZE, see the top-level
// CMakeLists.txt): OpenCV's parallel loops run on the calling thread. OpenCV's worker threads
// (TBB) are not instrumented: under TSan, which cannot see how they hand work over, they give
// reports of races inside OpenCV's loops that are none; under ASan, LeakSanitizer's check at
// exit crashed ("Tracer caught signal 11", exit 86) in a process that ended while they were
// still running (1 of 367 tests). The threads of stereodist's own stay as they are; `run` uses
// one OpenCV thread by default anyway (run.opencv_threads: 1).
#include <opencv2/core/utility.hpp>

namespace {

const bool kSerialOpenCv = [] {
  cv::setNumThreads(1);
  return true;
}();

}  // namespace
