// Linked into every program of a ThreadSanitizer build (STEREODIST_SANITIZE=thread, see the
// top-level CMakeLists.txt): OpenCV's parallel loops run on the calling thread. OpenCV's worker
// threads (TBB) are not instrumented, so TSan cannot see how they hand work over and reports
// races inside OpenCV's loops that are none. The threads of stereodist's own stay as they are;
// `run` uses one OpenCV thread by default anyway (run.opencv_threads: 1).
#include <opencv2/core/utility.hpp>

namespace {

const bool kSerialOpenCv = [] {
  cv::setNumThreads(1);
  return true;
}();

}  // namespace
