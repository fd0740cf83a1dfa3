// Where a command may write: never onto, into or around what it reads.
#pragma once

#include <filesystem>
#include <string_view>

#include "stereodist/app/source_options.h"
#include "stereodist/base/result.h"

namespace stereodist {

// Refuses (kInvalidArgument, naming both flags) an output that is, lies inside, or holds an
// input `source` names: the replayed session (--replay), the list file (--image-list) or a file
// the image globs match (--left-images, --right-images). Real paths are compared.
Status CheckOutputApartFromSource(const SourceOptions& source, const std::filesystem::path& out,
                                  std::string_view out_flag);

}  // namespace stereodist
