// The result lines `stereodist run` prints: human-readable text or JSON lines.
#pragma once

#include <string>

#include "stereodist/base/result.h"
#include "stereodist/pipeline/face_pipeline.h"

namespace stereodist {

enum class OutputFormat { kText, kJsonl };

// "text" or "jsonl"; anything else is kInvalidArgument naming the value.
Result<OutputFormat> ParseOutputFormat(const std::string& name);

// One line, without the newline:
//   frame 12  t=0.400 s  face 1: 0.874 m ± 0.006  at (-0.052, 0.021) m  conf 0.93
//   frame 13  t=0.433 s  no face
// With a reference frame each face ends with "  reference 0.912 m ± 0.006".
// (depth and position in m with 3 decimals; a sigma below 0.5 mm with 4.)
std::string FormatText(const FrameResult& result);

// One JSON object, keys in this order (box in rectified left px, lengths in m):
//   {"frame": 12, "t_ns": 400000000, "skew_ms": 0.0, "faces": [{"id": 1, "box": [x, y, w, h],
//    "disparity_px": 41.23, "depth_m": 0.874, "sigma_m": 0.006, "xyz_m": [-0.052, 0.021, 0.874],
//    "confidence": 0.93}]}
// With sync.mode not off, each face also has (after those) "raw_disparity_px",
// "sync_correction_px" (added to it), "sync_sigma_px", "right_velocity_px_s", "compensated",
// and the pair (after "faces") "sync_skew_ms" (the skew the measurement used), "delayed"
// (interpolate: waited for the next right frame), "time_offset_ms", "time_offset_sigma_ms",
// "time_offset_state" ("fixed"; "estimated": in use; "changing": in use, but the faces
// contradict it and a new value is not yet proven; "estimating": none in use, the stamps are
// taken as right and the value shown is the faces' unproven estimate; "stamps_right": none in
// use and the faces show the stamps right).
// Each face then ends with "sigma_calib_m" (the calibration's share of sigma_m) and, with a
// reference frame, "reference_distance_m" and "reference_sigma_m".
std::string FormatJsonl(const FrameResult& result);

// "fixed", "estimated", "changing", "estimating" or "stamps_right" (see FormatJsonl).
const char* TimeOffsetStateName(const TimeOffsetEstimate& offset);

// The time offset status event (a JSONL line told from frame lines by its "event" key):
//   {"event": "time_offset", "frame": 90, "t_ns": 3000000000, "time_offset_ms": 7.93,
//    "time_offset_sigma_ms": 0.24, "time_offset_state": "estimated", "samples": 90}
std::string FormatTimeOffsetEvent(const FrameResult& result);

std::string FormatResult(const FrameResult& result, OutputFormat format);

}  // namespace stereodist
