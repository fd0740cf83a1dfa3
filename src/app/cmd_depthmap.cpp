// `stereodist depthmap`: a full-frame disparity and depth map of one pair (two image files or
// one frame of a recorded session), written as PFM, 16-bit PNG, colour PNG and PLY.
#include <fmt/printf.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "stereodist/app/commands.h"
#include "stereodist/base/files.h"
#include "stereodist/base/output.h"
#include "stereodist/depthmap/depthmap.h"
#include "stereodist/depthmap/middlebury.h"
#include "stereodist/depthmap/outputs.h"
#include "stereodist/io/calibration.h"
#include "stereodist/io/image_codec.h"
#include "stereodist/io/session.h"

namespace stereodist {

namespace {

namespace fs = std::filesystem;

struct DepthmapFlags {
  std::string calib, left, right, replay, out;
  std::string middlebury_calib;  // a Middlebury 2014 calib.txt instead of --calib
  int64_t frame = 0;
  bool ply = false;
  bool force = false;
  bool no_refine = false;
  int min_disparity = 0, num_disparities = 0;
  std::string wls = "off";
  DepthMapOptions options;
};

int Fail(const Error& e) {
  std::fprintf(stderr, "stereodist depthmap: %s\n", e.message.c_str());
  return ExitCodeFor(e);
}

int Fail(ErrorCode code, const std::string& message) { return Fail(MakeError(code, message)); }

Result<cv::Mat> ReadImage(const fs::path& path, const char* which) {
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    return MakeError(ErrorCode::kNotFound, path.string() + ": no such " + which + " image");
  }
  return ReadImage(path, ImageRead::kColor);
}

// The median and the 5th/95th percentile of the finite values.
void Percentiles(const cv::Mat& depth_m, double* p5, double* p50, double* p95) {
  std::vector<float> v;
  for (int y = 0; y < depth_m.rows; ++y) {
    const float* z = depth_m.ptr<float>(y);
    for (int x = 0; x < depth_m.cols; ++x) {
      if (std::isfinite(z[x])) v.push_back(z[x]);
    }
  }
  *p5 = *p50 = *p95 = std::nan("");
  if (v.empty()) return;
  auto at = [&v](double q) {
    size_t k = static_cast<size_t>(q * (v.size() - 1));
    std::nth_element(v.begin(), v.begin() + k, v.end());
    return static_cast<double>(v[k]);
  };
  *p5 = at(0.05);
  *p50 = at(0.5);
  *p95 = at(0.95);
}

// The flags' combinations and the options they give; one-line errors (exit 2).
Status CheckFlags(const CLI::App& cmd, DepthmapFlags* f) {
  auto given = [&cmd](const char* name) { return cmd.count(name) > 0; };
  auto bad = [](const std::string& message) {
    return MakeError(ErrorCode::kInvalidArgument, message);
  };
  if (f->out.empty()) return bad("--out PREFIX is required");
  const bool pair = given("--left") || given("--right");
  if (pair && given("--replay")) return bad("give either --left/--right or --replay, not both");
  if (!pair && !given("--replay"))
    return bad("missing input: give --left and --right, or --replay");
  if (pair && (f->left.empty() || f->right.empty())) {
    return bad(given("--left") ? "--right is missing" : "--left is missing");
  }
  if (given("--frame") && !given("--replay")) return bad("--frame needs --replay");
  if (given("--num-disparities")) f->options.num_disparities = f->num_disparities;
  if (given("--min-disparity")) f->options.min_disparity_px = f->min_disparity;
  if (given("--num-disparities") && (given("--min-depth-m") || given("--max-depth-m"))) {
    return bad("give either --num-disparities or --min-depth-m/--max-depth-m, not both");
  }
  Result<WlsMode> wls = ParseWlsMode(f->wls);
  if (!wls) return wls.error();
  f->options.wls = *wls;
  if (f->no_refine) f->options.subpixel = SubpixelMethod::kOff;
  std::string error;
  if (!f->options.IsValid(&error)) return bad(error);
  return OkStatus();
}

// Refuses, before any work, an output that exists (unless --force) or that is, lies in or
// holds an input: an image, the calibration, the replayed session.
Status CheckOutputs(const DepthmapFlags& f, const DepthMapOutputPaths& paths,
                    const fs::path& geometry_yaml) {
  for (const fs::path* out :
       {&paths.disparity_pfm, &paths.depth_png, &paths.color_png, &paths.ply}) {
    for (auto [in, flag] : {std::pair<const std::string*, const char*>{&f.left, "--left"},
                            {&f.right, "--right"},
                            {&f.replay, "--replay"},
                            {&f.calib, "--calib"}}) {
      if (in->empty() || (out == &paths.ply && !f.ply)) continue;
      if (Status s = CheckOutputApartFromInput(*out, "--out", *in, flag); !s) return s;
    }
  }
  if (Status s = CheckOutputsWritable(paths, f.ply, f.force); !s) return s;
  std::error_code ec;
  if (!f.force && fs::exists(geometry_yaml, ec)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     geometry_yaml.string() + ": exists (use --force to overwrite)");
  }
  return OkStatus();
}

// The pair to measure: two image files, or one pair of a recorded session.
struct DepthmapInput {
  cv::Mat left, right;
  std::string source;              // for the report: "L + R" or "SESSION pair N"
  std::optional<Session> session;  // with --replay
};

Result<DepthmapInput> ReadInput(const CLI::App& cmd, const DepthmapFlags& f) {
  DepthmapInput in;
  if (cmd.count("--left") > 0 || cmd.count("--right") > 0) {
    Result<cv::Mat> l = ReadImage(f.left, "left");
    if (!l) return l.error();
    Result<cv::Mat> r = ReadImage(f.right, "right");
    if (!r) return r.error();
    in.left = *l;
    in.right = *r;
    in.source = f.left + " + " + f.right;
    return in;
  }
  Result<Session> session = ReadSession(f.replay);
  if (!session) return session.error();
  if (session->entries.empty()) {
    return MakeError(ErrorCode::kInvalidArgument, f.replay + ": the session has no frames");
  }
  const IndexEntry* entry = &session->entries.front();
  if (cmd.count("--frame") > 0) {
    entry = nullptr;
    for (const IndexEntry& e : session->entries) {
      if (static_cast<int64_t>(e.pair_id) == f.frame) entry = &e;
    }
    if (entry == nullptr) {
      return MakeError(ErrorCode::kInvalidArgument,
                       f.replay + ": no pair id " + std::to_string(f.frame) + " in " + kIndexFile +
                           " (ids " + std::to_string(session->entries.front().pair_id) + ".." +
                           std::to_string(session->entries.back().pair_id) + ")");
    }
  }
  Result<cv::Mat> l = ReadImage(session->dir / entry->cams[0].file, "left");
  if (!l) return l.error();
  Result<cv::Mat> r = ReadImage(session->dir / entry->cams[1].file, "right");
  if (!r) return r.error();
  in.left = *l;
  in.right = *r;
  in.source = f.replay + " pair " + std::to_string(entry->pair_id);
  in.session = std::move(*session);
  return in;
}

// The calibration (--middlebury-calib, or --calib, or the session's), and the options that
// follow from it: already rectified Middlebury images are kept as they are (full left view,
// doffs kept) with the scene's disparity bound unless a range is given.
Result<StereoCalibration> LoadCalibrationFor(const CLI::App& cmd, const DepthmapFlags& f,
                                             const DepthmapInput& in, DepthMapOptions* options) {
  auto given = [&cmd](const char* name) { return cmd.count(name) > 0; };
  if (!f.middlebury_calib.empty()) {
    Result<MiddleburyCalib> mc = LoadMiddleburyCalib(f.middlebury_calib);
    if (!mc) return mc.error();
    const DepthMapOptions mo = MiddleburyDepthMapOptions(*mc);
    if (!given("--num-disparities") && !given("--min-depth-m") && !given("--max-depth-m")) {
      options->num_disparities = mo.num_disparities;
      if (!given("--min-disparity")) options->min_disparity_px = mo.min_disparity_px;
    }
    options->view = RectifiedView::kFullLeft;
    if (!f.no_refine) options->subpixel = mo.subpixel;
    return mc->calib;
  }
  auto path = ResolveCalibration(f.calib, "", in.session ? &*in.session : nullptr);
  if (!path) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "missing calibration: give --calib (the session's manifest names none)");
  }
  Result<StereoCalibration> calib = LoadCalibration(*path);
  if (!calib) return calib.error();
  // R1..Q in the file are used as given; computed ones (stereoRectify's alpha-0 crop) are
  // replaced by the full left view so no left pixel is lost.
  bool has_rectification = false;
  try {
    cv::FileStorage fs_in(path->string(), cv::FileStorage::READ);
    has_rectification = fs_in.isOpened() && !fs_in["R1"].empty() && !fs_in["R1"].isNone();
  } catch (const cv::Exception&) {
  }
  options->view = has_rectification ? RectifiedView::kAsCalibrated : RectifiedView::kFullLeft;
  return calib;
}

// What was computed and written, for stdout.
std::string FormatReport(const DepthMap& map, const DepthmapInput& in, const DepthmapFlags& f,
                         const DepthMapOutputPaths& paths, const fs::path& geometry_yaml) {
  double p5, p50, p95;
  Percentiles(map.depth_m, &p5, &p50, &p95);
  std::string out;
  out += fmt::sprintf("input: %s (%dx%d)\n", in.source.c_str(), in.left.cols, in.left.rows);
  out += fmt::sprintf(
      "disparity range: %d..%d px (block %d, %s, WLS %s)\n", map.range.min_disparity_px,
      map.range.min_disparity_px + map.range.num_disparities - 1, f.options.block_size_px,
      f.options.mode.c_str(), map.wls_applied ? "on" : "off");
  out += fmt::sprintf("valid pixels: %.1f%% (%.1f%% filled)\n", 100.0 * map.valid_fraction,
                      100.0 * map.filled_fraction);
  out += fmt::sprintf("rectification: %s, written to %s\n",
                      f.options.view == RectifiedView::kFullLeft
                          ? "full left view (new P1 P2)"
                          : "as in the calibration file (R1 R2 P1 P2 Q)",
                      geometry_yaml.string().c_str());
  out += fmt::sprintf("depth: median %.3f m, 5%%..95%% %.3f..%.3f m\n", p50, p5, p95);
  out += fmt::sprintf("time: rectify %.0f ms, match %.0f ms, filter %.0f ms, total %.0f ms\n",
                      map.rectify_ms, map.match_ms, map.filter_ms, map.total_ms);
  out += fmt::sprintf("wrote: %s %s %s%s\n", paths.disparity_pfm.c_str(), paths.depth_png.c_str(),
                      paths.color_png.c_str(), f.ply ? " " + paths.ply.string() : std::string());
  return out;
}

int RunDepthmap(const CLI::App& cmd, DepthmapFlags f) {
  if (Status s = CheckFlags(cmd, &f); !s) return Fail(s.error());
  const DepthMapOutputPaths paths = OutputPathsFor(f.out);
  // The rectified geometry the outputs are in, beside them.
  const fs::path geometry_yaml = f.out + "_rectification.yaml";
  if (Status s = CheckOutputs(f, paths, geometry_yaml); !s) return Fail(s.error());
  if (cmd.count("--middlebury-calib") > 0 && cmd.count("--calib") > 0) {
    return Fail(ErrorCode::kInvalidArgument, "give either --calib or --middlebury-calib, not both");
  }
  Result<DepthmapInput> in = ReadInput(cmd, f);
  if (!in) return Fail(in.error());
  Result<StereoCalibration> calib = LoadCalibrationFor(cmd, f, *in, &f.options);
  if (!calib) return Fail(calib.error());
  Result<DepthMap> map = ComputeDepthMap(*calib, in->left, in->right, f.options);
  if (!map) return Fail(map.error());
  if (!map->range.note.empty()) {
    std::fprintf(stderr, "stereodist depthmap: %s\n", map->range.note.c_str());
  }
  if (Status s = WriteDepthMapOutputs(*map, paths, f.ply, f.force); !s) return Fail(s.error());
  if (Status s = WriteFileAtomic(geometry_yaml, CalibrationToYaml(map->rectification), f.force);
      !s) {
    return Fail(s.error());
  }
  // A closed pipe or a full disk is reported, not lost.
  if (Status s = WriteStdout(FormatReport(*map, *in, f, paths, geometry_yaml)); !s) {
    return Fail(s.error());
  }
  return 0;
}

}  // namespace

void RegisterDepthmapCommand(CLI::App& app, int* exit_code) {
  auto flags = std::make_shared<DepthmapFlags>();
  DepthMapOptions& o = flags->options;
  CLI::App* cmd = app.add_subcommand(
      "depthmap",
      "full-frame disparity and depth map of one pair: PREFIX_disparity.pfm, PREFIX_depth.png "
      "(16-bit mm), PREFIX_color.png, and with --ply PREFIX.ply");
  cmd->add_option("--calib", flags->calib, "calibration file (default: the session's)");
  cmd->add_option("--middlebury-calib", flags->middlebury_calib,
                  "a Middlebury 2014 calib.txt instead of --calib (images already rectified)");
  cmd->add_option("--left", flags->left, "left image file");
  cmd->add_option("--right", flags->right, "right image file");
  cmd->add_option("--replay", flags->replay, "a recorded session directory instead of images");
  cmd->add_option("--frame", flags->frame, "pair id in the session (default: the first pair)");
  cmd->add_option("--out", flags->out, "output prefix, e.g. out/scene");
  cmd->add_flag("--ply", flags->ply, "also write the point cloud PREFIX.ply");
  cmd->add_flag("--force", flags->force, "overwrite existing outputs");
  cmd->add_option("--min-disparity", flags->min_disparity,
                  "smallest disparity searched, px (default: from --max-depth-m)");
  cmd->add_option(
      "--num-disparities", flags->num_disparities,
      "number of disparities searched, a multiple of 16 (default: from the depth range)");
  cmd->add_option("--min-depth-m", o.min_depth_m, "nearest depth searched, m")
      ->capture_default_str();
  cmd->add_option("--max-depth-m", o.max_depth_m, "farthest depth searched, m (0: infinity)")
      ->capture_default_str();
  cmd->add_option("--block-size", o.block_size_px, "SGBM block size, odd px")
      ->capture_default_str();
  cmd->add_option("--sgbm-mode", o.mode, "StereoSGBM mode: sgbm, 3way or hh")
      ->capture_default_str();
  cmd->add_option("--lr-max-diff", o.lr_max_diff_px, "left-right check tolerance, px")
      ->capture_default_str();
  cmd->add_flag("--no-refine", flags->no_refine,
                "skip the sub-pixel refinement (SGBM's own sub-pixel values, pixel-locked)");
  // The help does not ask DepthMapHasWls(): that loads ximgproc (and GDAL behind it) on every
  // start of the program.
  cmd->add_option("--wls", flags->wls,
                  "WLS filter: off, on or auto (needs opencv-contrib's ximgproc, "
                  "Debian libopencv-contrib406)")
      ->capture_default_str();
  cmd->callback([cmd, flags, exit_code] { *exit_code = RunDepthmap(*cmd, *flags); });
}

}  // namespace stereodist
