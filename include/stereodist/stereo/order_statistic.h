// Exact order statistics of doubles (the fits' robust residual scales): cheaper than
// std::nth_element, and what it gives, to the bit.
#pragma once

#include <cstddef>
#include <vector>

namespace stereodist {

// The value std::nth_element(v, v + k, v + n) leaves at v[k] (k < n), to the bit, also with
// -0.0 or NaN among the values; `v` itself is not reordered. `scratch` is working memory that
// keeps its capacity (results never depend on it). Thread-safe for distinct `scratch`.
double SelectRank(const double* v, size_t n, size_t k, std::vector<double>* scratch);

// SelectRank(v, n, n / 2), the upper median; 0 for n == 0.
inline double Median(const double* v, size_t n, std::vector<double>* scratch) {
  return n == 0 ? 0.0 : SelectRank(v, n, n / 2, scratch);
}

}  // namespace stereodist
