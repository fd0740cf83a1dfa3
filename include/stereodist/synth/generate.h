// The synthetic data generator behind `stereodist-synth`: face sequences with ground truth,
// chessboard calibration sessions, and a planes scene with a per-pixel depth truth.
//
// Ground-truth conventions (ground_truth.csv, GroundTruthFace):
//  - frame: the RECTIFIED LEFT camera frame of the session's exact calibration.yaml
//    (X_rect = R1 * X_left; x right, y down, z forward; metres). This is the generator's world.
//  - point: the face centre point = the point on the card surface at the centre of the
//    photo's detected (Haar) face box, roughly between the eyes and the nose bridge.
//    xyz_m is that point, depth_m its Z.
//  - box_px: x, y, w, h of the projection (P1) into the rectified left image of the face
//    box's outline as it lies on the curved card (the box the Haar detector finds on the photo).
//  - time: the face as it is at the LEFT frame's capture instant (its timestamp without the
//    stamping jitter; with a rolling shutter, the instant of the image's centre row). Each
//    camera is rendered at its own capture instant, so the right view of a moving face shows
//    it where it is `skew` later or earlier.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/io/session.h"
#include "stereodist/synth/render.h"
#include "stereodist/synth/rig.h"

namespace stereodist::synth {

// Settings shared by every mode: the rig, the two sensors, output form.
struct CommonOptions {
  std::filesystem::path out_dir;                  // session (or image) directory to create
  RigSpec rig = DefaultRigSpec();                 // the virtual cameras
  SensorSpec left_sensor{1.0, 0.0, 1.5};          // left camera response
  SensorSpec right_sensor{1.08, 4.0, 1.5};        // right camera: brighter, offset
  uint64_t seed = 1;                              // all randomness derives from this
  double fps = 30.0;                              // frame rate for timestamps
  int jpeg_quality = 85;                          // 1..100, as MJPEG from a webcam
  bool png = false;                               // store lossless PNG instead of JPEG
  bool images = false;                            // left_%04d.png/right_%04d.png, no session
  bool force = false;                             // replace an existing output
  int64_t timestamp_base_ns = 1'000'000'000'000;  // CLOCK_MONOTONIC-like start (1000 s)
  // Free-running clocks. The right camera really captures `right_skew_ms` after the left one
  // (negative: before), at most half a frame period either way; its clock runs
  // `right_clock_ppm` parts per million slower (negative: faster), so the skew drifts by
  // period * ppm * 1e-6 per frame and wraps at +-half a period (each left frame is paired with
  // the right frame nearest in time; a right frame that would pair twice drops the left one).
  double right_skew_ms = 0.0;         // ms, true capture skew of the first pair (right - left)
  double right_clock_ppm = 0.0;       // ppm, right clock rate error (skew drift)
  double timestamp_offset_ms = 0.0;   // ms, right timestamps misstate the true skew by this
  double timestamp_jitter_ms = 0.15;  // ms, sigma of per-frame stamping jitter (not rendered)
  double rolling_shutter_ms = 0.0;    // ms, readout time first to last row (both cameras); 0 =
                                      // global shutter
  double exposure_ms = 0.0;           // ms, exposure time (motion blur); 0 = instantaneous

  bool IsValid(std::string* error) const;
};

// A change of the right camera's time offset during the run: auto exposure steps the
// exposure time, so the exposure midpoint moves against the stamp.
struct OffsetStep {
  double t_s = 0.0;       // s since the first left frame (true capture time of the right frame)
  double delta_ms = 0.0;  // ms added to the offset from then on
};

// What a live capture does to the frames; all off by default. With any of them (or
// live_pairing) each camera's frames are stamped at their own capture instants, the lost ones
// removed, and the rest paired by their stamps with the live pairer (capture/pairer.h), so the
// session is what a live run would have recorded.
struct CaptureFaults {
  double drop_rate = 0.0;             // share of pairs that never arrive (both frames lost)
  int drop_burst = 1;                 // gaps are 1..drop_burst frames long (uniform)
  double drop_one_camera_rate = 0.0;  // share of its frames each camera loses on its own
  std::vector<OffsetStep> timestamp_offset_steps;  // on top of timestamp_offset_ms
  double pair_tolerance_ms = -1.0;  // ms, the pairer's tolerance; < 0 = half a frame period
  bool live_pairing = false;        // pair by the stamps even without drops or steps

  bool Active() const;
  bool IsValid(const CommonOptions& common, std::string* error) const;
};

// The true time offset of the right stamps at the right frame's capture instant `t_s` (s since
// the first left frame): timestamp_offset_ms plus the steps taken by then, ms.
double TimestampOffsetMsAt(const CommonOptions& common, const CaptureFaults& faults, double t_s);

struct PathKey {
  double t_s = 0.0;
  double value = 0.0;
};

struct FacesOptions {
  CommonOptions common;
  CaptureFaults faults;                           // drops, offset steps, live pairing
  int frames = 120;                               // frame pairs to render
  int faces = 1;                                  // 0, 1 or 2 (side by side, different depths)
  double min_depth_m = 0.4;                       // nearest face centre depth
  double max_depth_m = 2.5;                       // farthest face centre depth
  std::vector<std::filesystem::path> face_files;  // photos; empty = bundled; face i uses i % n
  double face_width_m = 0.16;                     // width of the detected face box on the card
  double card_radius_m = 0.20;                    // curvature of the head-shaped card
  double background_depth_m = 3.5;                // textured wall behind the faces
  double max_yaw_deg = 10.0;                      // head turn added to facing the rig
  // "sweep": depth min..max..min once over the sequence with per-frame jitter (fast, for
  // accuracy over the depth range); "walk": smooth motion of a person, sideways and in depth,
  // with changes of direction and the speeds below (one face).
  std::string motion = "sweep";
  double lateral_speed_mps = 0.3;  // m/s, walk: highest sideways speed
  double depth_speed_mps = 0.3;    // m/s, walk: highest speed towards/away from the rig
  // "path" (the random scenario's motion): sideways and depth each move between keys with a
  // cosine ease (at rest at every key: pauses and changes of direction); the nod and the head
  // turn are the walk's. x keys are fractions -1..1 of the sideways range visible at min depth.
  std::vector<PathKey> path_x;  // (t_s, x_frac), t_s increasing from 0
  std::vector<PathKey> path_z;  // (t_s, z_m), t_s increasing from 0
  // The right camera's response at the last frame; from right_sensor at the first frame it
  // changes linearly over the run (auto exposure and white balance of a real webcam). Unset =
  // constant.
  std::optional<SensorSpec> right_sensor_end;
  nlohmann::json scenario;  // what --scenario random drew (written into the manifest)

  bool IsValid(std::string* error) const;
};

// The right sensor at `t_s` seconds of a faces run (right_sensor_end ramp).
SensorSpec RightSensorAt(const FacesOptions& options, double t_s);
// The sideways amplitude of the path motion (m): x keys are fractions of it.
double PathLateralAmplitudeM(const FacesOptions& options, const StereoRig& rig);
// When the face first moves sideways, s since the first left frame (0 unless a path says).
double LateralMotionStartS(const FacesOptions& options);

// True capture instants of one written pair (seconds from the first left frame; with a
// rolling shutter, of the centre row) and the frame sequence numbers of each camera.
struct PairCapture {
  uint64_t left_sequence = 0;
  uint64_t right_sequence = 0;
  double left_s = 0.0;
  double right_s = 0.0;
  double skew_ms() const { return (right_s - left_s) * 1e3; }
  // Stamps as recorded (LivePairCaptures); unset: FrameOutput stamps the pair itself.
  bool stamped = false;
  int64_t left_stamp_ns = 0;
  int64_t right_stamp_ns = 0;
};

// The free-running clock model of CommonOptions for `left_frames` left frames: the pairs that
// are written (a left frame whose nearest right frame was already paired is dropped).
std::vector<PairCapture> PairCaptures(const CommonOptions& options, int left_frames);

// The frames a live run would have recorded under `faults`: left frame i captured at i / fps,
// right frame k at right_skew_ms + k / fps (1 + right_clock_ppm 1e-6), lost frames removed,
// each stamped (offset with its steps, jitter) and paired by the live pairer. Sequence numbers
// count lost frames too (a gap shows in the index). `lost` gets the frames lost per camera.
std::vector<PairCapture> LivePairCaptures(const CommonOptions& options, const CaptureFaults& faults,
                                          int left_frames, std::array<int, 2>* lost = nullptr);

// Pose of one face in one frame, world (= rectified left) frame.
struct FacePose {
  Eigen::Vector3d centre_world = Eigen::Vector3d::Zero();  // face centre point on the card
  double yaw_rad = 0.0;  // rotation about world y; 0 = card facing along -z
};

// The configured trajectory: face `face` (0-based) at time `frame` (in left frame periods
// since the first left frame; fractional between frames).
//  - sweep: depth sweeps min..max..min once over the sequence (triangle wave, uniform
//    coverage, face 1 half a period out of phase) plus smooth and per-frame jitter of about
//    2 %, clamped to [min, max]; x and y wander smoothly inside the region where the face box
//    is visible in both rectified views. Between frames the pose is interpolated linearly.
//  - walk: sums of two sinusoids per axis (seeded phases) whose peak speeds are the configured
//    ones, inside the depth range and the region visible in both views at min depth.
FacePose FaceTrajectory(const FacesOptions& options, const StereoRig& rig, double frame, int face);

struct ChessboardOptions {
  CommonOptions common;
  int cols = 9;                 // inner corners per row
  int rows = 6;                 // inner corners per column
  double square_m = 0.025;      // square side
  int views = 30;               // stereo pairs
  double min_distance_m = 0.4;  // board centre depth range
  double max_distance_m = 1.2;
  double max_tilt_deg = 35.0;   // board normal vs. the optical axis
  double border_squares = 1.0;  // white margin around the squares
  double background_depth_m = 3.5;
  // Views turned by 180 degrees in the board's plane (evenly spread over the sequence): a
  // board with both counts odd or both even looks the same, only its corner order flips.
  double turned_fraction = 0.0;
  // A ChArUco board instead: markers of `marker_m` from ArUco dictionary `aruco_dictionary`
  // (cv::aruco::PREDEFINED_DICTIONARY_NAME; `aruco_dictionary_name` goes into the manifest)
  // in its white squares. Its views need only `min_visible_fraction` of the inner corners in
  // both images, so part of the board may be out of view.
  bool charuco = false;
  double marker_m = 0.0175;
  int aruco_dictionary = 5;  // DICT_5X5_100
  std::string aruco_dictionary_name = "DICT_5X5_100";
  double min_visible_fraction = 0.5;

  bool IsValid(std::string* error) const;
};

// True pose of a board view: X_left = R(rvec) * X_board + t (OpenCV's calibrateCamera
// convention; board corner (i, j) at (i * square, j * square, 0)).
struct BoardPose {
  std::array<double, 3> rvec_left{};
  std::array<double, 3> tvec_left_m{};
};

struct PlanesOptions {
  CommonOptions common;
  bool IsValid(std::string* error) const;
};

struct GenerateSummary {
  std::filesystem::path out_dir;
  int frames = 0;                          // pairs written
  double render_ms_per_camera = 0;         // mean ray-casting time per camera frame
  double sensor_encode_ms_per_camera = 0;  // noise + JPEG/PNG per camera frame
  double total_s = 0;
  std::vector<BoardPose> board_poses;  // chessboard mode
};

Result<GenerateSummary> GenerateFaces(const FacesOptions& options);
Result<GenerateSummary> GenerateChessboard(const ChessboardOptions& options);
Result<GenerateSummary> GeneratePlanes(const PlanesOptions& options);

// Name of the calibration file written beside the session, and of the planes depth truth.
inline constexpr const char* kSynthCalibrationFile = "calibration.yaml";
inline constexpr const char* kDepthTruthFile = "depth_truth.pfm";

}  // namespace stereodist::synth
