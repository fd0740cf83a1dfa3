#include "stereodist/pipeline/output.h"

#include <fmt/printf.h>

#include <cmath>
#include <cstdio>

namespace stereodist {

namespace {

// Fixed-point number without a negative zero ("-0.000" would differ between runs only by
// the sign of a rounding residue).
std::string Num(double v, int decimals) {
  std::string s = fmt::sprintf("%.*f", decimals, v);
  if (s[0] == '-' && s.find_first_not_of("-0.") == std::string::npos) s.erase(0, 1);
  return s;
}

}  // namespace

Result<OutputFormat> ParseOutputFormat(const std::string& name) {
  if (name == "text") return OutputFormat::kText;
  if (name == "jsonl") return OutputFormat::kJsonl;
  return MakeError(ErrorCode::kInvalidArgument,
                   "--format: '" + name + "' is not one of text, jsonl");
}

std::string FormatText(const FrameResult& r) {
  std::string s = fmt::sprintf("frame %llu  t=%s s", static_cast<unsigned long long>(r.frame),
                               Num(r.t_ns * 1e-9, 3).c_str());
  if (r.faces.empty()) return s + "  no face";
  for (const FaceMeasurement& f : r.faces) {
    // A sub-millimetre sigma keeps one significant digit instead of printing "0.000".
    s += "  face " + std::to_string(f.id) + ": " + Num(f.depth_m, 3) + " m \u00b1 " +
         Num(f.sigma_m, f.sigma_m < 0.0005 ? 4 : 3) + "  at (" + Num(f.xyz_m[0], 3) + ", " +
         Num(f.xyz_m[1], 3) + ") m  conf " + Num(f.confidence, 2);
    if (f.reference_distance_m) {
      s += "  reference " + Num(*f.reference_distance_m, 3) + " m \u00b1 " +
           Num(f.reference_sigma_m, f.reference_sigma_m < 0.0005 ? 4 : 3);
    }
  }
  return s;
}

std::string FormatJsonl(const FrameResult& r) {
  std::string s = fmt::sprintf(
      "{\"frame\": %llu, \"t_ns\": %lld, \"skew_ms\": ", static_cast<unsigned long long>(r.frame),
      static_cast<long long>(r.t_ns));
  s += Num(r.skew_ms, 3) + ", \"faces\": [";
  const bool sync = r.sync_mode != SyncMode::kOff;
  for (size_t i = 0; i < r.faces.size(); ++i) {
    const FaceMeasurement& f = r.faces[i];
    if (i) s += ", ";
    s += fmt::sprintf("{\"id\": %d, \"box\": [%ld, %ld, %ld, %ld], ", f.id, std::lround(f.box.x),
                      std::lround(f.box.y), std::lround(f.box.width), std::lround(f.box.height));
    s += "\"disparity_px\": " + Num(f.disparity_px, 3) + ", \"depth_m\": " + Num(f.depth_m, 4) +
         ", \"sigma_m\": " + Num(f.sigma_m, 4) + ", \"xyz_m\": [" + Num(f.xyz_m[0], 4) + ", " +
         Num(f.xyz_m[1], 4) + ", " + Num(f.xyz_m[2], 4) +
         "], \"confidence\": " + Num(f.confidence, 2);
    if (sync) {
      s += ", \"raw_disparity_px\": " + Num(f.raw_disparity_px, 3) +
           ", \"sync_correction_px\": " + Num(f.sync_correction_px, 3) +
           ", \"sync_sigma_px\": " + Num(f.sync_sigma_px, 3) +
           ", \"right_velocity_px_s\": " + Num(f.right_velocity_px_s, 1) +
           ", \"compensated\": " + (f.compensated ? "true" : "false");
    }
    s += ", \"sigma_calib_m\": " + Num(f.sigma_calib_m, 4);
    if (f.reference_distance_m) {
      s += ", \"reference_distance_m\": " + Num(*f.reference_distance_m, 4) +
           ", \"reference_sigma_m\": " + Num(f.reference_sigma_m, 4);
    }
    s += "}";
  }
  s += "]";
  if (sync) {
    const TimeOffsetEstimate& o = r.time_offset;
    s += ", \"sync_skew_ms\": " + Num(r.sync_skew_ms, 3) +
         ", \"delayed\": " + (r.delayed ? "true" : "false") +
         ", \"time_offset_ms\": " + Num(o.offset_ms, 3) +
         ", \"time_offset_sigma_ms\": " + Num(o.sigma_ms, 3) + ", \"time_offset_state\": \"" +
         TimeOffsetStateName(o) + "\"";
  }
  return s + "}";
}

const char* TimeOffsetStateName(const TimeOffsetEstimate& o) {
  if (o.fixed) return "fixed";
  if (o.determined) return o.changing ? "changing" : "estimated";
  return o.stamps_confirmed ? "stamps_right" : "estimating";
}

std::string FormatTimeOffsetEvent(const FrameResult& r) {
  const TimeOffsetEstimate& o = r.time_offset;
  return fmt::sprintf("{\"event\": \"time_offset\", \"frame\": %llu, \"t_ns\": %lld, ",
                      static_cast<unsigned long long>(r.frame), static_cast<long long>(r.t_ns)) +
         "\"time_offset_ms\": " + Num(o.offset_ms, 3) +
         ", \"time_offset_sigma_ms\": " + Num(o.sigma_ms, 3) + ", \"time_offset_state\": \"" +
         TimeOffsetStateName(o) + "\", \"samples\": " + std::to_string(o.samples) + "}";
}

std::string FormatResult(const FrameResult& result, OutputFormat format) {
  return format == OutputFormat::kJsonl ? FormatJsonl(result) : FormatText(result);
}

}  // namespace stereodist
