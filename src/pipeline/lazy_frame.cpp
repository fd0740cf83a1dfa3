#include "stereodist/pipeline/lazy_frame.h"

#include <algorithm>
#include <string>

#include "stereodist/base/files.h"
#include "stereodist/capture/frame_decoder.h"

namespace stereodist {

void LazyFrame::BeginDeferred(const EncodedImage& image, cv::Size size) {
  buffer_.create(size, CV_8UC1);  // allocated once
  raw_ = buffer_;
  row_valid_.assign(size.height, 0);
  source_ = &image;
  failed_ = false;
}

void LazyFrame::BeginDecoded(const cv::Mat& gray) {
  raw_ = gray;
  row_valid_.assign(gray.rows, 1);
  source_ = nullptr;
  failed_ = false;
}

Status LazyFrame::Need(std::vector<cv::Range>* want, uint64_t* passes) {
  const int h = static_cast<int>(row_valid_.size());
  std::sort(want->begin(), want->end(),
            [](const cv::Range& a, const cv::Range& b) { return a.start < b.start; });
  missing_.clear();
  int covered = 0;  // rows above this were looked at
  for (const cv::Range& r : *want) {
    for (int y = std::max(r.start, covered); y < std::min(r.end, h); ++y) {
      if (row_valid_[y]) continue;
      if (!missing_.empty() && missing_.back().end == y) {
        ++missing_.back().end;
      } else {
        missing_.emplace_back(y, y + 1);
      }
    }
    covered = std::max(covered, r.end);
  }
  if (missing_.empty()) return OkStatus();
  if (!source_ || source_->empty() || failed_) {
    failed_ = true;
    return MakeError(ErrorCode::kCorrupt,
                     "rows " + std::to_string(missing_[0].start) + ".. cannot be decoded");
  }
  ++*passes;
  const int64_t c0 = StageCpuNs();
  const Status s = DecodeDeferredRows(*source_, missing_, &raw_);
  decode_cpu_ns_ += StageCpuNs() - c0;
  if (!s) {
    failed_ = true;
    return s;
  }
  for (const cv::Range& r : missing_) {
    std::fill(row_valid_.begin() + r.start, row_valid_.begin() + r.end, 1);
  }
  return OkStatus();
}

void LazyFrame::Keep() {
  if (!source_) {
    if (raw_.data != buffer_.data) {
      raw_.copyTo(buffer_);  // the buffer is reused
      raw_ = buffer_;
    }
    kept_.kind = EncodedImage::Kind::kNone;
    kept_.packed.release();
    return;
  }
  if (source_ == &kept_) return;
  kept_.kind = source_->kind;
  kept_.width = source_->width;
  kept_.height = source_->height;
  kept_.stride = source_->stride;
  kept_.bytes.assign(source_->bytes.begin(), source_->bytes.end());
  kept_.packed = source_->packed;
  source_ = &kept_;
}

void LazyFrame::ScrambleInvalidRows(uint8_t value) {
  for (int y = 0; y < static_cast<int>(row_valid_.size()); ++y) {
    if (!row_valid_[y]) raw_.row(y).setTo(cv::Scalar(value));
  }
}

std::vector<cv::Range> LazyFrame::rows_valid() const {
  std::vector<cv::Range> rows;
  for (int y = 0; y < static_cast<int>(row_valid_.size()); ++y) {
    if (!row_valid_[y]) continue;
    if (!rows.empty() && rows.back().end == y) {
      ++rows.back().end;
    } else {
      rows.emplace_back(y, y + 1);
    }
  }
  return rows;
}

int64_t LazyFrame::TakeDecodeCpuNs() {
  const int64_t ns = decode_cpu_ns_;
  decode_cpu_ns_ = 0;
  return ns;
}

}  // namespace stereodist
