// Replay backends: a recorded session, two image sequences, or an OpenCV image list.
#pragma once

#include <filesystem>
#include <memory>
#include <string>

#include "stereodist/capture/frame_source.h"
#include "stereodist/io/session.h"

namespace stereodist {

enum class Pace {
  kRealtime,  // honour the recorded timestamps
  kFast,      // deliver as fast as the consumer takes them
};

struct ReplayOptions {
  Pace pace = Pace::kFast;   // tests and benchmarks use kFast
  bool loop = false;         // start again at the end (timestamps keep increasing)
  int64_t max_frames = 0;    // stop after this many pairs; 0 = no limit
  double fps = 30.0;         // frames per second for image sequences (no timestamps there)
  bool want_color = false;   // also decode colour frames
  bool keep_stored = false;  // keep the stored bytes (for re-recording)

  bool IsValid(std::string* error) const;
};

// Each factory checks its input up front (paths exist, globs match, counts, image sizes)
// and fails with a one-line message naming the file or argument.
Result<std::unique_ptr<FrameSource>> OpenSessionReplay(const std::filesystem::path& dir,
                                                       const ReplayOptions& options);
Result<std::unique_ptr<FrameSource>> OpenImageSequenceReplay(const std::string& left_glob,
                                                             const std::string& right_glob,
                                                             const ReplayOptions& options);
// An OpenCV image list (FileStorage with a sequence of file names, alternating left/right,
// relative names resolved against the list's folder), as samples/cpp/stereo_calib.cpp reads.
Result<std::unique_ptr<FrameSource>> OpenImageListReplay(const std::filesystem::path& list,
                                                         const ReplayOptions& options);

}  // namespace stereodist
