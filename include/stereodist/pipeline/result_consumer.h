// What takes a run's results. Everything that reacts to a processed pair (the output lines, the
// time offset events, the health warning, annotation, the service, the web page) is one of
// these, and RunPipeline hands each pair to a list of them.
#pragma once

#include <functional>
#include <type_traits>
#include <utility>

#include "stereodist/base/result.h"
#include "stereodist/pipeline/face_pipeline.h"

namespace stereodist {

class ResultConsumer {
 public:
  virtual ~ResultConsumer() = default;

  // Called on the pipeline thread for every processed pair, in order. A failed Status (stdout
  // closed: EPIPE) ends the run with that error; the consumers after this one do not see the
  // pair.
  virtual Status OnResult(const FrameResult& result) = 0;
};

// A consumer made of one function (tests, benchmarks, a one-off). A function returning void
// cannot fail.
class ResultSink : public ResultConsumer {
 public:
  template <typename F>
  requires std::is_invocable_v<F&, const FrameResult&> ResultSink(
      F f) {  // NOLINT(google-explicit-constructor): lambdas convert
    if constexpr (std::is_void_v<std::invoke_result_t<F&, const FrameResult&>>) {
      fn_ = [f = std::move(f)](const FrameResult& r) mutable {
        f(r);
        return OkStatus();
      };
    } else {
      fn_ = std::move(f);
    }
  }
  Status OnResult(const FrameResult& r) override { return fn_(r); }

 private:
  std::function<Status(const FrameResult&)> fn_;
};

}  // namespace stereodist
