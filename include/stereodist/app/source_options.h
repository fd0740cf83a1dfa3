// Frame-source selection shared by run, record, calibrate and check-calib: the command-line
// flags, and opening the FrameSource they name.
#pragma once

#include <CLI/CLI.hpp>
#include <memory>
#include <string>

#include "stereodist/capture/frame_source.h"
#include "stereodist/capture/live_source.h"
#include "stereodist/capture/replay_source.h"

namespace stereodist {

struct SourceOptions {
  std::string replay_dir;       // --replay DIR
  std::string left_images;      // --left-images GLOB
  std::string right_images;     // --right-images GLOB
  std::string image_list;       // --image-list FILE
  std::string pace = "fast";    // --pace realtime|fast (replay only)
  bool loop = false;            // --loop
  int64_t max_frames = 0;       // --max-frames N (0 = all)
  double fps = 30.0;            // --fps for image sequences
  std::string left_device;      // --left DEV
  std::string right_device;     // --right DEV
  std::string fallback_replay;  // the configured default sequence when no camera is present
  LiveOptions live;             // capture settings (from the config file)
  bool want_color = false;
  bool keep_stored = false;

  // Which source the flags select: "replay", "images", "list", "live" or "" (none given).
  std::string Selected() const;
};

// Adds --replay, --left-images, --right-images, --image-list, --pace, --loop, --max-frames,
// --fps, --left, --right to `cmd`, writing into `opts` (which must outlive parsing).
void AddSourceFlags(CLI::App* cmd, SourceOptions* opts);

// Opens what the flags name. With no source flag: live cameras if configured and present,
// otherwise `fallback_replay` (saying so on stderr). Errors are one-line; code kInvalidArgument
// or kNotFound for bad input (exit 2).
Result<std::unique_ptr<FrameSource>> OpenSource(const SourceOptions& opts);

}  // namespace stereodist
