#include "stereodist/app/output_checks.h"

#include <string>
#include <utility>

#include "stereodist/base/files.h"

namespace stereodist {

Status CheckOutputApartFromSource(const SourceOptions& source, const std::filesystem::path& out,
                                  std::string_view out_flag) {
  if (!source.replay_dir.empty()) {
    if (Status s = CheckOutputApartFromInput(out, out_flag, source.replay_dir, "--replay"); !s) {
      return s;
    }
  }
  if (!source.image_list.empty()) {
    if (Status s = CheckOutputApartFromInput(out, out_flag, source.image_list, "--image-list");
        !s) {
      return s;
    }
  }
  for (auto [glob, flag] :
       {std::pair<const std::string*, const char*>{&source.left_images, "--left-images"},
        {&source.right_images, "--right-images"}}) {
    if (glob->empty()) continue;
    auto files = ExpandGlob(*glob);
    if (!files) continue;  // the source reports a glob that matches nothing
    for (const std::string& f : *files) {
      if (Status s = CheckOutputApartFromInput(out, out_flag, f, flag); !s) return s;
    }
  }
  return OkStatus();
}

}  // namespace stereodist
