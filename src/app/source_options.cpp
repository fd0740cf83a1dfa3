#include "stereodist/app/source_options.h"

#include <cstdio>
#include <vector>

namespace stereodist {

namespace {

std::vector<std::string> GivenGroups(const SourceOptions& o) {
  std::vector<std::string> g;
  if (!o.replay_dir.empty()) g.push_back("replay");
  if (!o.left_images.empty() || !o.right_images.empty()) g.push_back("images");
  if (!o.image_list.empty()) g.push_back("list");
  if (!o.left_device.empty() || !o.right_device.empty()) g.push_back("live");
  return g;
}

Result<ReplayOptions> MakeReplayOptions(const SourceOptions& o) {
  ReplayOptions r;
  if (o.pace == "realtime") {
    r.pace = Pace::kRealtime;
  } else if (o.pace == "fast") {
    r.pace = Pace::kFast;
  } else {
    return MakeError(ErrorCode::kInvalidArgument,
                     "--pace '" + o.pace + "': expected realtime or fast");
  }
  r.loop = o.loop;
  r.max_frames = o.max_frames;
  r.fps = o.fps;
  r.want_color = o.want_color;
  r.keep_stored = o.keep_stored;
  if (std::string why; !r.IsValid(&why)) return MakeError(ErrorCode::kInvalidArgument, why);
  return r;
}

Result<std::unique_ptr<FrameSource>> OpenLive(const SourceOptions& o, const std::string& left,
                                              const std::string& right) {
  LiveOptions live = o.live;
  live.left_device = left;
  live.right_device = right;
  live.want_color = o.want_color;
  live.keep_stored = o.keep_stored;
  if (o.max_frames < 0) return MakeError(ErrorCode::kInvalidArgument, "--max-frames must be >= 0");
  live.max_pairs = o.max_frames;
  return OpenLiveSource(live);
}

}  // namespace

std::string SourceOptions::Selected() const {
  auto g = GivenGroups(*this);
  return g.empty() ? "" : g.front();
}

void AddSourceFlags(CLI::App* cmd, SourceOptions* opts) {
  cmd->add_option("--replay", opts->replay_dir, "Replay a recorded session (directory)");
  cmd->add_option("--left-images", opts->left_images, "Left image sequence (glob, quoted)");
  cmd->add_option("--right-images", opts->right_images, "Right image sequence (glob, quoted)");
  cmd->add_option("--image-list", opts->image_list,
                  "OpenCV image list (YAML/XML, alternating left/right file names)");
  cmd->add_option("--pace", opts->pace, "Replay pace: realtime or fast")
      ->check(CLI::IsMember({"realtime", "fast"}));
  cmd->add_flag("--loop", opts->loop, "Replay: start again at the end");
  cmd->add_option("--max-frames", opts->max_frames, "Stop after N pairs (0 = no limit)");
  cmd->add_option("--fps", opts->fps, "Frame rate of image sequences (they carry no timestamps)");
  cmd->add_option("--left", opts->left_device,
                  "Left camera: /dev/v4l/by-id/..., /dev/v4l/by-path/... or /dev/videoN");
  cmd->add_option("--right", opts->right_device, "Right camera (as --left)");
}

Result<std::unique_ptr<FrameSource>> OpenSource(const SourceOptions& o) {
  const auto groups = GivenGroups(o);
  if (groups.size() > 1) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "--replay, --left-images/--right-images, --image-list and --left/--right "
                     "are alternatives; pass only one of them");
  }
  const std::string sel = groups.empty() ? "" : groups.front();
  if (sel == "live") {
    if (o.left_device.empty())
      return MakeError(ErrorCode::kInvalidArgument, "--right needs --left");
    if (o.right_device.empty())
      return MakeError(ErrorCode::kInvalidArgument, "--left needs --right");
    return OpenLive(o, o.left_device, o.right_device);
  }
  if (sel.empty()) {
    const bool configured = !o.live.left_device.empty() && !o.live.right_device.empty();
    if (configured && LiveCamerasPresent(o.live)) {
      return OpenLive(o, o.live.left_device, o.live.right_device);
    }
    if (o.fallback_replay.empty()) {
      std::string why = configured ? "cameras " + o.live.left_device + " and " +
                                         o.live.right_device + " are not both present"
                                   : "no cameras configured";
      return MakeError(ErrorCode::kInvalidArgument,
                       "no frame source: " + why +
                           " and no fallback replay; pass --left DEV --right DEV, --replay DIR, "
                           "--left-images/--right-images or --image-list");
    }
    std::fprintf(stderr, "stereodist: note: %s; replaying %s instead\n",
                 configured ? ("cameras " + o.live.left_device + " and " + o.live.right_device +
                               " are not both present")
                                  .c_str()
                            : "no cameras configured",
                 o.fallback_replay.c_str());
  }
  auto ro = MakeReplayOptions(o);
  if (!ro) return ro.error();
  if (sel.empty()) return OpenSessionReplay(o.fallback_replay, *ro);
  if (sel == "replay") return OpenSessionReplay(o.replay_dir, *ro);
  if (sel == "images") {
    if (o.left_images.empty()) {
      return MakeError(ErrorCode::kInvalidArgument, "--right-images needs --left-images");
    }
    if (o.right_images.empty()) {
      return MakeError(ErrorCode::kInvalidArgument, "--left-images needs --right-images");
    }
    return OpenImageSequenceReplay(o.left_images, o.right_images, *ro);
  }
  return OpenImageListReplay(o.image_list, *ro);
}

}  // namespace stereodist
