// Shared by the benchmarks.
#pragma once

#include "stereodist/base/files.h"

namespace stereodist::bench {

// CPU time of the calling thread in milliseconds: on a shared machine it is what one core
// spends, where wall time also counts waiting for the core.
inline double ThreadCpuMs() { return static_cast<double>(ThreadCpuNs()) * 1e-6; }

}  // namespace stereodist::bench
