#include "stereodist/pipeline/consumers.h"

#include <fmt/format.h>

#include "stereodist/base/logging.h"
#include "stereodist/base/output.h"
#include "stereodist/pipeline/annotate.h"

namespace stereodist {

namespace fs = std::filesystem;

Status OutputLines::OnResult(const FrameResult& r) {
  return WriteStdoutLine(FormatResult(r, format_));
}

Status TimeOffsetEvents::OnResult(const FrameResult& r) {
  if (r.sync_mode == SyncMode::kOff) return OkStatus();
  const TimeOffsetEstimate& o = r.time_offset;
  const std::string state = TimeOffsetStateName(o);
  const std::string now = fmt::format("{:.3f} {:.3f} {}", o.offset_ms, o.sigma_ms, state);
  if (printed_.empty() || state_ != state ||
      (now != printed_ && r.t_ns - printed_t_ns_ >= 2'000'000'000)) {
    if (Status s = WriteStdoutLine(FormatTimeOffsetEvent(r)); !s) return s;
    printed_ = now;
    state_ = state;
    printed_t_ns_ = r.t_ns;
  }
  return OkStatus();
}

Status HealthWarning::OnResult(const FrameResult& r) {
  if (watch_.Observe(r)) {
    spdlog::warn("{}", NoDisparityWarning(watch_.pairs(), watch_.measured(), min_depth_m_,
                                          max_depth_m_, min_disparity_px_, max_disparity_px_));
  }
  return OkStatus();
}

Result<std::unique_ptr<Annotator>> Annotator::Create(const fs::path& dir, bool force) {
  std::error_code ec;
  if (fs::exists(dir, ec)) {
    if (!fs::is_directory(dir, ec)) {
      return MakeError(ErrorCode::kInvalidArgument, dir.string() + ": --annotate needs a folder");
    }
    if (!force && !fs::is_empty(dir, ec)) {
      return MakeError(ErrorCode::kInvalidArgument,
                       dir.string() + ": folder is not empty (pass --force to overwrite)");
    }
  } else {
    fs::create_directories(dir, ec);
    if (ec) return MakeError(ErrorCode::kIo, dir.string() + ": cannot create: " + ec.message());
  }
  return std::unique_ptr<Annotator>(new Annotator(dir, force));
}

Status Annotator::OnResult(const FrameResult& r) {
  if (failed_) return OkStatus();
  if (Status s = WriteAnnotation(dir_, r, force_); !s) {
    spdlog::error("--annotate: {} (no more annotations written)", s.error().message);
    failed_ = true;
  }
  return OkStatus();
}

}  // namespace stereodist
