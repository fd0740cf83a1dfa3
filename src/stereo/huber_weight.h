// Private to module stereo: the Huber weight of the fits' iteratively reweighted least squares.
#pragma once

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace stereodist {

// The Huber weight of a residual of magnitude `ar` (k: the threshold): 1 up to k, k / ar
// beyond (NaN for NaN), computed without a branch: outliers come at random, and a branch on
// them mispredicts.
inline double HuberWeight(double ar, double k) {
#if defined(__SSE2__)
  const __m128d a = _mm_set_sd(ar), kv = _mm_set_sd(k);
  const __m128d inlier = _mm_cmple_sd(a, kv);
  return _mm_cvtsd_f64(
      _mm_or_pd(_mm_and_pd(inlier, _mm_set_sd(1.0)), _mm_andnot_pd(inlier, _mm_div_sd(kv, a))));
#else
  return ar <= k ? 1.0 : k / ar;
#endif
}

}  // namespace stereodist
