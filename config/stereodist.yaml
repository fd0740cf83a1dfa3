# stereodist configuration: every option with its default and its unit.
# Pass with `stereodist run --config FILE`; command-line flags override these values.
# An unknown key or a bad value is an error naming the key (exit code 2).
# Relative paths are relative to this file's folder.

depth:
  min_m: 0.3               # m; nearest face measured (sets the largest disparity searched)
  max_m: 3.0               # m; farthest face measured (sets the smallest disparity searched)
  min_face_width_m: 0.13   # m; narrowest face box expected (smallest face searched, at max_m)
  max_face_width_m: 0.30   # m; widest face box expected (largest face searched, at min_m)

detect:
  cascade_path: /usr/share/opencv4/haarcascades/haarcascade_frontalface_alt2.xml  # Haar cascade (opencv-data; alt2: 2.5x cheaper per face than _default)
  min_face_px: 0           # px; smallest face box searched; 0 = focal_px * min_face_width_m / max_m
  max_face_px: 0           # px; largest face box searched; 0 = focal_px * max_face_width_m / min_m
  search_scale_factor: 1.3 # ratio; pyramid step of the full-image search
  search_min_neighbors: 3  # count; overlapping detections a new face needs
  search_frames_tracking: 90  # frames; one full search for new faces is spread over this many while faces are tracked
  search_frames_idle: 15   # frames; the same while no face is tracked (the first frame has a whole one; motion is searched at once)
  search_downscale: true   # pyramid levels of scale >= 2 first on the image shrunk by 2, 4, ... (OpenCV steps 1 px above scale 2: 1/4 the windows), confirmed at full resolution around what they find
  search_skip_unchanged: true   # a part of the full search that found nothing is skipped while its part of the image is unchanged since (tracked faces aside)
  unchanged_threshold_grey: 6   # grey levels (1/4 scale image); a change larger than this anywhere in the part runs it again
  track_margin: 0.35       # fraction of the face size; search area around a known face, per side
  track_min_margin_px: 32  # px; and at least this many pixels (small far faces move as many pixels as near ones)
  track_window_px: 30      # px; a known face is downscaled to about this width before searching
  track_scale_factor: 1.12 # ratio; pyramid step near a known face
  track_min_neighbors: 2   # count; overlapping detections a known face needs
  track_min_scale: 0.8     # ratio; smallest size searched near a known face, relative to it
  track_max_scale: 1.3     # ratio; largest size searched near a known face, relative to it
  motion_search: true      # also search, at every size, where the image changed since the last frame
  motion_threshold_grey: 12  # grey levels (1/4 scale image); a change that counts as motion
  motion_max_area_frac: 0.3  # fraction of the image; more change than this (lighting, shake) is not searched
  scene_change_frac: 0.5   # fraction of the image; more change than this (a cut, a new person filling the view) gets the complete search at once

disparity:
  inner_width_frac: 0.56     # fraction of box width; measured inner face (excludes background and ears)
  inner_height_frac: 0.64    # fraction of box height; measured inner face (excludes hair and chin)
  inner_center_y_frac: 0.56  # fraction of box height from the top; vertical centre of the inner face
  center_y_frac: 0.5         # fraction of box height from the top; the reported face centre point
  max_inner_width_px: 56     # px; larger faces are measured on images downscaled by 2, 4, ...
  window_radius_px: 3        # px at the measuring scale; ZNCC window is (2r+1)^2
  min_coarse_zncc: 0.3       # correlation; whole-face match needed along the epipolar line
  min_zncc: 0.5              # correlation; per-pixel matches below are rejected
  min_texture_grey: 1.5      # grey levels; windows with less standard deviation are rejected
  lr_tolerance_px: 1.0       # px at the measuring scale; left-right consistency tolerance
  relief_frac: 0.12          # fraction of the disparity; per-pixel search around the face's disparity
  min_relief_px: 2           # px at the measuring scale; per-pixel search at least this wide each way
  presmooth_sigma_px: 0.7    # px at the measuring scale; Gaussian applied before matching
  refine_iterations: 8       # count; Gauss-Newton iterations of the whole-face refinement (0 = off)
  min_valid_fraction: 0.2    # fraction of inner-face pixels that must pass every check
  sigma_floor_px: 0.012      # px; added in quadrature: residual interpolation/JPEG bias not in the noise term
  center_sigma_frac: 0.02    # fraction of box width; uncertainty of the face centre's position

tracker:
  max_coast_frames: 2      # frames; a face the detector misses is still reported this long at its predicted box
  max_lost_frames: 10      # frames; a face without detection or depth this long loses its id
  velocity_gain: 0.7       # 0..1; how fast the predicted box motion follows new detections
  box_smoothing: 0.0       # 0..1; weight of the prediction in the reported box (0 = detector's box)
  follow_frames: 4         # frames; a face is followed by whole-face matching this long between Haar runs near it (0 = Haar every frame)
  follow_min_zncc: 0.8     # correlation; a weaker match is re-anchored by Haar at once
  follow_inner_width_px: 40  # px; the followed inner face is matched at a scale where it is at most this wide
  follow_max_shift_frac: 0.2 # fraction of box width; search around the predicted motion when following
  coast_confidence: 0.7    # factor; confidence multiplier per frame a face is reported undetected

filter:
  enabled: false           # true: constant-velocity Kalman filter per face; false: raw per-frame values
  accel_sigma_mps2: 4.0    # m/s^2; white-noise acceleration of a head (brisk head movements)
  reset_innovation_sigma: 4  # sigma; a jump beyond this restarts the filter at the new value

sync:
  mode: interpolate        # interpolate (up to one frame later), extrapolate (no latency) or off (cameras triggered together): bring the right view of each face to the left frame's instant (free-running webcams; README, sync)
  time_offset_ms: auto     # ms; the timestamps' constant error (right stamp skew minus true skew); auto = the calibration file's time_offset_ms if it has one, else estimated online
  estimate_time_offset: true  # regress the disparity on the sideways image velocity to estimate time_offset_ms
  vertical_every_pairs: 1  # count; the estimate's second signal (the faces' vertical offset) is measured on every Nth pair: its errors are slow, so fewer lose little and save CPU
  offset_prior_in_sigma: false  # true: while no offset is proven, sigma carries its prior (stamps right, or at even odds off by N(0, 6 ms)) instead of what the faces show the stamps are at least off by: honest where they are off, over-cautious in the first second where they are right

capture:
  left_device: ""          # path; /dev/v4l/by-id/... (stable), /dev/v4l/by-path/... or /dev/videoN
  right_device: ""         # path; the right camera, as left_device
  pixel_format: auto       # auto, MJPG, YUYV or GREY
  width: 640               # px asked for (the driver may change it; logged)
  height: 480              # px asked for
  fps: 30.0                # frames per second asked for
  buffer_count: 3          # count; mmap buffers per camera (2..4 keeps frames fresh)
  pair_tolerance_ms: -1.0  # ms; largest left/right timestamp difference of a pair; < 0 = half a frame period
  frame_timeout_ms: 2000   # ms; a camera silent this long is treated as stalled and reopened
  reopen_backoff_min_ms: 200   # ms; first retry delay after a camera is lost
  reopen_backoff_max_ms: 5000  # ms; longest retry delay
  controls:
    exposure: auto         # auto, manual or leave
    exposure_time_100us: -1  # 100 us units; manual exposure time; -1 = leave as is
    gain: -1               # driver units; -1 = leave as is
    white_balance: auto    # auto, manual or leave
    white_balance_temperature_k: -1  # kelvin, with manual white balance; -1 = leave as is
    power_line_frequency_hz: -1      # Hz; 0 (off), 50 or 60; -1 = leave as is

source:
  replay: demo             # path; session replayed when no source flag is given and no camera is present
  pace: realtime           # realtime (recorded timestamps) or fast (as fast as processed)
  fps: 30.0                # frames per second given to image sequences (they have no timestamps)

run:
  calibration: ""          # path; calibration when --calib is not given; "" = the replayed session's calibration.yaml
  format: text             # text or jsonl
  opencv_threads: 1        # threads OpenCV may use; 0 = OpenCV's default (all cores)

mqtt:
  url: ""                  # mqtt://HOST[:PORT] (1883) or mqtts://HOST[:PORT] (8883); "" = off (--mqtt)
  rig_name: ""             # topics are stereodist/<rig_name>/...; "" = the host name
  ca_file: ""              # path; the broker's CA certificate (PEM), required for mqtts://
  credentials_file: ""     # path; USER:PASSWORD on the first line (chmod 600); "" = anonymous
  max_rate_hz: 10.0        # Hz; most .../faces messages per second (0 = one per pair with faces)
  nearest_threshold_m: 0.02  # m; retained .../nearest is republished when it moves this much
  queue_size: 256          # messages; bounded queue while the broker is slow or away (drops oldest)
  keepalive_s: 30          # s; MQTT keep-alive
  reconnect_min_s: 1       # s; first reconnect delay, doubled up to reconnect_max_s
  reconnect_max_s: 30      # s; longest reconnect delay
  homeassistant_discovery: false  # publish Home Assistant MQTT discovery (nearest distance, face present)
  homeassistant_prefix: homeassistant  # Home Assistant's discovery topic prefix

metrics:
  listen: ""               # ADDR:PORT serving Prometheus /metrics, e.g. 127.0.0.1:9480; "" = off (--metrics)

service:
  status_interval_s: 5.0   # s; systemd STATUS= and MQTT .../status period

http:
  listen: ""               # ADDR:PORT serving the web page, e.g. 127.0.0.1:8480; "" = off (--http)
  token_file: ""           # path; access token (first line, >= 16 chars); required off loopback (--http-token-file)
  stream_fps: 10.0         # frames/s; most live-view frames a client gets
  stream_width: 640        # px; default live-view width (?width= picks 160..1920)
  jpeg_quality: 75         # 1..100; live-view JPEG quality
  max_stream_clients: 4    # count; live-view connections at once (more get 503)
  max_event_clients: 4     # count; event-stream connections at once (more get 503)
  max_connections: 256               # count; connections open at once (also --metrics); at the cap the oldest idle is closed, else the new one refused
  max_connections_per_client: 64     # count; the same, per client address
  header_timeout_ms: 2000            # ms; the request line, headers and body must arrive within this
  keep_alive_timeout_s: 5            # s; an idle connection between two requests is closed after this
  write_timeout_s: 5                 # s; a client that takes nothing for this long is dropped (streams too)
  request_threads: 4                 # count; threads answering requests that are not streams
