#include "stereodist/base/quantiles.h"

#include <algorithm>
#include <cmath>

namespace stereodist {

namespace {

constexpr double kMinMagnitude = 1e-3;
constexpr double kMaxMagnitude = 1e6;
constexpr double kBinRatio = 1.004;  // bin width: 0.4 % of the value
const double kLogRatio = std::log(kBinRatio);
const int kBins = static_cast<int>(std::ceil(std::log(kMaxMagnitude / kMinMagnitude) / kLogRatio));

}  // namespace

int StreamQuantiles::Bin(double magnitude) {
  const int b = static_cast<int>(std::floor(std::log(magnitude / kMinMagnitude) / kLogRatio));
  return std::clamp(b, 0, kBins - 1);
}

double StreamQuantiles::BinValue(int bin) {
  // The bin's geometric middle: within half a bin (0.2 %) of every value in it.
  return kMinMagnitude * std::exp((bin + 0.5) * kLogRatio);
}

void StreamQuantiles::Add(double value) {
  if (!std::isfinite(value)) return;
  ++count_;
  sum_ += value;
  if (pos_.empty()) {
    if (exact_.size() < kExactSamples) {
      exact_.push_back(value);
      return;
    }
    // From here on the histogram: the exact values go into it and their memory is freed.
    pos_.assign(kBins, 0);
    neg_.assign(kBins, 0);
    for (double v : exact_) AddToHistogram(v);
    std::vector<double>().swap(exact_);
  }
  AddToHistogram(value);
}

void StreamQuantiles::AddToHistogram(double value) {
  const double m = std::abs(value);
  if (m < kMinMagnitude) {
    ++zero_;
  } else if (value > 0) {
    ++pos_[Bin(m)];
  } else {
    ++neg_[Bin(m)];
  }
}

namespace {

// The rank of quantile q among `count` sorted values: floor(q * count), the last for q = 1.
uint64_t QuantileRank(uint64_t count, double q) {
  return std::min<uint64_t>(
      count - 1, static_cast<uint64_t>(std::clamp(q, 0.0, 1.0) * static_cast<double>(count)));
}

}  // namespace

double Quantile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  const uint64_t rank = QuantileRank(values.size(), q);
  std::nth_element(values.begin(), values.begin() + static_cast<long>(rank), values.end());
  return values[rank];
}

double StreamQuantiles::Quantile(double q) const {
  if (count_ == 0) return 0.0;
  if (pos_.empty()) return stereodist::Quantile(exact_, q);
  const uint64_t rank = QuantileRank(count_, q);
  // Ascending: negative values from the largest magnitude down, then ~0, then positive ones.
  uint64_t seen = 0;
  for (int b = kBins - 1; b >= 0; --b) {
    seen += neg_[b];
    if (seen > rank) return -BinValue(b);
  }
  seen += zero_;
  if (seen > rank) return 0.0;
  for (int b = 0; b < kBins; ++b) {
    seen += pos_[b];
    if (seen > rank) return BinValue(b);
  }
  return BinValue(kBins - 1);
}

size_t StreamQuantiles::MemoryBytes() const {
  return exact_.capacity() * sizeof(double) +
         (pos_.capacity() + neg_.capacity()) * sizeof(uint64_t);
}

}  // namespace stereodist
