// Median and other quantiles of a stream of values in bounded memory: a daemon that runs for
// weeks cannot keep every pair's processing time for its summary (16 bytes a pair is 1.2 GB
// after a month at 30 fps). Exact while there are at most `kExactSamples` values; beyond that
// a histogram with logarithmic bins (each 0.4 % wide, both signs, magnitudes 1e-3 to 1e6:
// milliseconds from 1 us to 17 min; values beyond are counted in the end bins) gives each
// quantile to within 0.2 % of its value, in 83 kB. Thread-bound value.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace stereodist {

// The value at quantile q in [0, 1] of `values`: the sorted values' element floor(q * n) (the
// last for q = 1; Quantile(v, 0.5) is the upper median). 0 when empty.
double Quantile(std::vector<double> values, double q);

class StreamQuantiles {
 public:
  static constexpr size_t kExactSamples = 4096;

  void Add(double value);
  uint64_t count() const { return count_; }
  double sum() const { return sum_; }
  // The value at quantile q in [0, 1]: the sorted values' element floor(q * count) (the last
  // for q = 1), exactly while count() <= kExactSamples, else within 0.2 % of it. 0 when empty.
  double Quantile(double q) const;
  // Bytes held (bounded whatever the count).
  size_t MemoryBytes() const;

 private:
  void AddToHistogram(double value);
  static int Bin(double magnitude);
  static double BinValue(int bin);

  uint64_t count_ = 0;
  double sum_ = 0.0;
  std::vector<double> exact_;  // while count_ <= kExactSamples
  std::vector<uint64_t> pos_;  // histogram of positive values by Bin()
  std::vector<uint64_t> neg_;  // of negative values, by Bin() of the magnitude
  uint64_t zero_ = 0;          // values of magnitude below the first bin
};

}  // namespace stereodist
