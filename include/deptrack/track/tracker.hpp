#pragma once
// Per-camera 2-D tracker of the departing aircraft (the dissertation's §4.5,
// made robust): frame differencing |I_t − I_{t−k}| with an adaptive gap k,
// a threshold band, open/close, connected components in a search window, and
// a constant-velocity Kalman filter per image axis that predicts the next
// window, gates candidates and coasts through short losses. A track is only
// confirmed after M of N consistent detections, so birds, grass and noise do
// not start one; a global illumination jump is detected and coasted over.
// A large, slow target (hundreds of pixels, creeping a fraction of a pixel
// per frame) leaves almost no difference: it is found as foreground against
// a background model of the static scene and followed as its silhouette
// (TrackerOptions::background, silhouette_follow). Each detection carries
// the centroid noise the tracker measures (Observation2d::sigma_px).
//
// Timing: the centroid of a difference image lies between the aircraft's
// positions in the two frames compared, so every observation is stamped at
// the midpoint (t_{i−k} + t_i)/2 of the two frames' UTC stamps; its `frame`
// field is the newer frame's index. Area and bounding box are those of the
// difference blob (both positions together), not of the aircraft silhouette.
//
// Options are documented in README.md ("Tracker options") and in
// config/tracker.toml, which holds the defaults.

#include <toml++/toml.h>

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <string>
#include <vector>

#include "deptrack/camera/camera.hpp"
#include "deptrack/core/time.hpp"
#include "deptrack/io/tracks.hpp"
#include "deptrack/video/frame.hpp"

namespace deptrack::track {

enum class SearchMode { kWindow, kFullFrame };        // TOML "window" / "full_frame"
enum class StartRegion { kSide, kRect, kFullFrame };  // TOML "side" / "rect" / "full_frame"
enum class StartSide { kLeft, kRight };               // TOML "left" / "right"
enum class CentroidMode { kBinary, kIntensity };      // TOML "binary" / "intensity"

// Every knob of the tracker. Defaults suit a 640×480 camera at 25–30 fps
// seeing a dark aircraft against a brighter sky or runway. Value type.
struct TrackerOptions {
  // --- Frame differencing |I_t − I_{t−k}| ---------------------------------
  int frame_gap = 4;         // k at acquisition (and always, when adaptive_gap is off), frames
  bool adaptive_gap = true;  // the dissertation's shift register: adapt k to the image motion
  int frame_gap_max = 30;    // upper bound on k; the tracker keeps this many past frames
  // While tracking, k grows by one per frame while the predicted motion over
  // k frames is below gap_min_separation_px (slow take-off roll, long range),
  // and shrinks while it is above gap_max_separation_px.
  double gap_min_separation_px = 4.0;
  double gap_max_separation_px = 10.0;

  // --- Threshold band on the absolute difference, grey levels ---------------
  int diff_low_gray = 20;    // pixels with low <= |diff| <= high are foreground
  int diff_high_gray = 255;  // lower than 255 to ignore saturated flashes

  // --- Morphology (square kernels, odd sizes) -------------------------------
  bool open = true;  // removes specks of sensor noise
  int open_kernel_px = 3;
  bool close = true;  // joins the two lobes of the difference blob
  int close_kernel_px = 5;

  // --- Search window --------------------------------------------------------
  SearchMode search = SearchMode::kWindow;  // kFullFrame: whole frame every frame (costly)
  // Where a track may start (acquisition). kSide: the band of rows
  // [start_row_top_px, start_row_bottom_px) within start_side_width_px of
  // the start_side edge, where the aircraft begins its roll; kRect: the
  // rectangle below; kFullFrame: anywhere.
  StartRegion start_region = StartRegion::kSide;
  StartSide start_side = StartSide::kLeft;
  int start_side_width_px = 320;
  int start_row_top_px = 160;
  int start_row_bottom_px = 400;
  int start_rect_x_px = 0;
  int start_rect_y_px = 0;
  int start_rect_width_px = 640;
  int start_rect_height_px = 480;
  // While tracking, the window is the predicted difference blob (last blob
  // size plus the motion over k frames) ± window_margin_px +
  // window_sigma × the predicted position sigma, + window_coast_growth_px
  // per coasted frame.
  double window_margin_px = 12.0;
  double window_sigma = 4.0;
  double window_coast_growth_px = 2.0;

  // --- Candidates -----------------------------------------------------------
  double acquire_min_area_px = 12.0;  // smallest blob that may start a track
  double track_min_area_px = 3.0;     // smallest blob accepted by a running track
  double max_area_px = 50000.0;       // larger blobs are rejected (cloud shadow, camera shake)
  double merge_gap_px = 2.0;          // components this close (box gap) form one blob
  // The two opposite-signed lobes of a moving blob (its two ends along the
  // motion) are paired into one blob when their centroids are this close
  // (while acquiring; a running track pairs within its predicted blob size).
  double lobe_pair_max_px = 100.0;
  double gate_chi2 = 16.0;  // innovation gate, χ² with 2 degrees of freedom
  CentroidMode centroid = CentroidMode::kIntensity;  // weight pixels by |diff|, or binary
  // A running track refuses blobs whose lobe balance (Blob::balance) exceeds
  // this: a single lobe is where the aircraft was or is, not the midpoint.
  double max_lobe_imbalance = 0.6;
  // A running track refuses blobs whose area differs from its recent
  // (smoothed) area by more than this factor either way: an aircraft does not
  // change size from frame to frame, a bird crossing it does.
  double max_area_ratio = 1.6;

  // --- Silhouette measurement -----------------------------------------------
  // The difference blob finds the aircraft, but its centroid is that of the
  // leading and trailing edges, which for a resolved aircraft (tens to
  // hundreds of pixels) is biased by its shape. With this on, each detection
  // is re-measured in the newer frame alone: around the blob, the background
  // is a plane fitted to the window's border, the silhouette is where the
  // frame departs from it by more than silhouette_sigma noise sigmas, and
  // the observation is the departure-weighted centroid stamped at the newer
  // frame's time (no midpoint). Falls back to the difference blob when the
  // silhouette is not clean (too small, or touching the window border).
  bool silhouette = true;
  double silhouette_sigma = 4.0;        // threshold, noise sigmas of the border
  int silhouette_margin_px = 8;         // window = blob box ± this
  double silhouette_min_area_px = 6.0;  // smaller silhouettes fall back
  // While tracking a resolved target (its last silhouette wider or taller
  // than 12 px), measure the silhouette first, where the last one was moved
  // to the prediction, stamped at the newer frame; the difference blob is
  // used only when that fails. A target creeping 0.1 px per frame leaves no
  // usable difference even k = frame_gap_max frames apart.
  bool silhouette_follow = true;

  // --- Background model (acquisition of large, slow targets) ---------------
  // A model of the static scene, kept at 1/background_scale of the image
  // resolution (area-averaged) and blended with each frame at
  // background_rate where the frame matches it (foreground and the track's
  // window are not blended in; every 16th update blends all of the frame
  // outside the track's window, so a lasting change of the scene is
  // absorbed within ~16/background_rate frames). A frame's departure from
  // it beyond background_diff_gray (after removing the frame-wide mean
  // offset: illumination changes) is foreground; a foreground part of at
  // least background_min_area_px full-image pixels inside the start region
  // is re-measured as a silhouette and becomes a candidate of the same M-of-N
  // and motion checks as a difference blob (a stationary object, a bird, a
  // cloud edge or a shake do not move like an aircraft through N frames).
  // Beside it the tracker keeps a full-resolution reference of the scene
  // (what stood still and was not foreground, outside the track's window),
  // against which silhouettes are measured where the window's border
  // cannot describe the background (textured ground, the horizon).
  bool background = true;
  int background_scale = 4;
  double background_rate = 0.02;
  int background_diff_gray = 20;
  double background_min_area_px = 400.0;
  int background_warmup_frames = 8;  // frames before the model is used

  // --- Measured centroid noise -----------------------------------------------
  // With this on, the centroid noise is measured online from the second
  // differences of successive detections of one kind (silhouette or
  // difference blob; robust running estimate), reported per observation in
  // sigma_px (never below min_noise_px) and used as the Kalman measurement
  // noise once known; measurement_noise_px is the value until then.
  bool measured_noise = true;
  double min_noise_px = 0.02;

  // --- Kalman filter (per axis: position, velocity; pixels, seconds) --------
  double accel_noise_px_s2 = 20.0;    // white-acceleration density: q = value², px²/s³
  double measurement_noise_px = 0.5;  // one-sigma centroid noise

  // --- Track management -----------------------------------------------------
  int confirm_hits = 4;    // M: a track is confirmed after M detections ...
  int confirm_window = 6;  // N: ... within N consecutive frames
  // Motion that a confirmed track must show (checked at confirmation; the
  // Kalman gate keeps it consistent afterwards). Speeds in px per frame.
  double max_speed_px_per_frame = 8.0;
  double min_speed_px_per_frame = 0.05;
  double max_vertical_ratio = 1.0;  // |v_y| <= ratio × |v_x| (+ 2σ): mostly horizontal
  // The track is dropped after more than max_coast_frames + k consecutive
  // frame pairs without a detection (an occlusion of n frames spoils n + k
  // pairs of frames k apart).
  int max_coast_frames = 10;
  double end_area_px = 4.0;  // the track ends when the blob stays below this area ...
  int end_frames = 5;        // ... for this many consecutive detections
  int max_tentatives = 8;    // unconfirmed hypotheses kept during acquisition
  // Confirmed tracks followed at once (MultiTracker): a bird, a landing
  // aircraft or a shaking pole holds one while another is free to find the
  // departure; the stereo fusion decides which one that is.
  int max_tracks = 3;

  // --- Illumination changes --------------------------------------------------
  // The frame mean is measured on a sparse grid (every step-th pixel of every
  // step-th row); a jump above illumination_jump_gray between the two frames
  // differenced skips that pair (the track coasts). Smaller offsets are
  // subtracted from the difference when illumination_compensation is on.
  int illumination_grid_step_px = 16;
  double illumination_jump_gray = 10.0;
  bool illumination_compensation = true;
  // A frame pair whose window has more than this fraction of pixels in the
  // threshold band (a local shadow or flash) is skipped the same way.
  double max_changed_fraction = 0.5;

  // Empty when usable, else a message naming the offending key.
  std::string Validate() const;
};

// [tracker] TOML table → options. Unknown or mistyped keys and values that
// Validate() rejects → ConfigError naming `where` (the file), the line and
// the key; missing keys keep their defaults.
// With `effective`, every key's value in effect (read or default) is
// recorded there: what `deptrack run --check-config` prints.
// `start` holds the values of the keys the table does not set.
TrackerOptions TrackerOptionsFromToml(const toml::table& table, const std::string& where,
                                      toml::table* effective = nullptr,
                                      const TrackerOptions& start = {});
// The [tracker] table of a TOML file (config/tracker.toml). ConfigError
// naming the file (and line and column) when it is missing, not TOML, has
// no [tracker] table or a bad key.
TrackerOptions LoadTrackerOptions(const std::string& path);
// The same from the file's text; `source_name` names it in messages.
TrackerOptions TrackerOptionsFromText(const std::string& text, const std::string& source_name);

// Counters since construction. Thread-compatible value.
struct TrackerStats {
  std::int64_t frames = 0;                 // frames given to Process
  std::int64_t detections = 0;             // kDetected observations emitted
  std::int64_t coasted = 0;                // kCoasting observations emitted
  std::int64_t tracks_started = 0;         // confirmed tracks
  std::int64_t tracks_dropped = 0;         // tracks ended (misses, small blob, left the image)
  std::int64_t rejected_candidates = 0;    // blobs refused (area, gate, motion, capacity)
  std::int64_t illumination_skips = 0;     // frame pairs skipped for an illumination change
  std::int64_t silhouette_detections = 0;  // kDetected observations measured as silhouettes
  std::int64_t background_candidates = 0;  // acquisition candidates from the background model
};

// ---------------------------------------------------------------------------
// Building blocks, exposed so that they can be tested on their own.

// One blob of the difference image, in full-image pixel coordinates (pixel
// (x, y) has its centre at (x, y)).
struct Blob {
  Eigen::Vector2d px{0, 0};  // centroid
  double area_px = 0.0;      // foreground pixels after morphology
  io::PixelBox bbox;
  // Σ(newer − older) / Σ|newer − older| over the blob, in [−1, 1]: near 0
  // for a moving aircraft (the lobe it left and the lobe it entered cancel),
  // near ±1 for a single lobe (something appeared or vanished: a target
  // coming out of or going behind an occlusion, a fast bird, a flash).
  double balance = 0.0;
};

// The silhouette of a dark (or bright) target in one frame around `box`:
// background plane fitted to the border of box ± margin, departure-weighted
// centroid of the pixels departing from it by more than sigma × the
// border's noise. nullopt when there is no clean silhouette (too small, or
// more than a few of its pixels on the window border: clutter, a cloud).
// With a `reference` image of the scene without the aircraft (CV_8UC1, the
// frame's size; empty: none), the departure is measured from it instead,
// and the border's patch removes only what changed since (light): the
// silhouette of an aircraft in front of textured ground or across the
// horizon is then found whole. A reference of another size or type →
// InputError.
struct Silhouette {
  Eigen::Vector2d px{0, 0};
  double area_px = 0.0;  // Σ departure / the departure's 95th percentile
  io::PixelBox bbox;
};
std::optional<Silhouette> MeasureSilhouette(const cv::Mat& plane, const io::PixelBox& box,
                                            int margin_px, double sigma, double min_area_px,
                                            const cv::Mat& reference = cv::Mat());

// The image stages: difference, threshold band, open/close, connected
// components, merging of nearby components, centroids. Work is confined to
// the window. Holds scratch images so that steady-state use does not
// allocate. Thread-compatible.
class BlobDetector {
 public:
  explicit BlobDetector(const TrackerOptions& opts) : opts_(opts) {}
  struct Result {
    std::vector<Blob> blobs;
    double changed_fraction = 0.0;  // of window pixels in the threshold band, before morphology
  };
  // Blobs of |newer − (older + offset_gray)| inside `window` (clipped to the
  // image by the caller). Both planes CV_8UC1 of the same size. Components
  // within merge_gap_px are one blob; the two opposite-signed lobes of a
  // moving blob are paired when their centroids are within lobe_pair_max_px.
  const Result& Detect(const cv::Mat& newer, const cv::Mat& older, const cv::Rect& window,
                       double offset_gray, double lobe_pair_max_px);

 private:
  TrackerOptions opts_;
  Result result_;
  cv::Mat shifted_, diff_, mask_, labels_, stats_, centroids_, open_kernel_, close_kernel_;
  struct Component {
    double area = 0, sum_w = 0, sum_wx = 0, sum_wy = 0, sum_signed = 0, sum_abs = 0, cx = 0, cy = 0;
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // inclusive box, window coordinates
    bool merged = false;                 // already added to its root
    double Balance() const { return sum_abs > 0 ? sum_signed / sum_abs : 0.0; }
    double Cx(CentroidMode mode) const {
      return mode == CentroidMode::kIntensity && sum_w > 0 ? sum_wx / sum_w : cx;
    }
    double Cy(CentroidMode mode) const {
      return mode == CentroidMode::kIntensity && sum_w > 0 ? sum_wy / sum_w : cy;
    }
  };
  struct LobePair {
    double distance;
    int a, b;
  };
  void MergeIntoRoots();
  std::vector<Component> components_;
  std::vector<int> parent_, roots_;
  std::vector<LobePair> pairs_;
  std::vector<char> paired_;
};

// Constant-velocity Kalman filter, two states (position px, velocity px/s)
// per image axis; the axes are independent. Continuous white-acceleration
// process noise of density q = accel_noise_px_s2² (Q = q [dt³/3 dt²/2;
// dt²/2 dt]). Value type.
class PixelKalman {
 public:
  PixelKalman() = default;
  PixelKalman(TimeNs t, const Eigen::Vector2d& px, double position_sigma_px,
              double velocity_sigma_px_s);
  // The state advanced to time t (dt < 0 is treated as 0).
  PixelKalman Predicted(TimeNs t, double accel_noise_px_s2) const;
  // χ² of the innovation of a position measurement with noise sigma r_px.
  double Mahalanobis2(const Eigen::Vector2d& z_px, double r_px) const;
  void Update(const Eigen::Vector2d& z_px, double r_px);
  // Moves the position estimate, keeping velocity and covariance.
  void SetPosition(const Eigen::Vector2d& px) {
    x_[0] = px.x();
    y_[0] = px.y();
  }

  TimeNs time() const { return t_; }
  Eigen::Vector2d position_px() const { return {x_[0], y_[0]}; }
  Eigen::Vector2d velocity_px_s() const { return {x_[1], y_[1]}; }
  Eigen::Vector2d position_sigma_px() const;
  Eigen::Vector2d velocity_sigma_px_s() const;

 private:
  TimeNs t_ = 0;
  Eigen::Vector2d x_{0, 0}, y_{0, 0};  // (position, velocity) of each axis
  Eigen::Matrix2d px_cov_ = Eigen::Matrix2d::Identity(), py_cov_ = Eigen::Matrix2d::Identity();
};

// Online one-sigma noise of a sequence of position measurements of a target
// moving at near-constant velocity: each three successive measurements give
// a second divided difference whose variance is σ² times a known factor of
// their time spacing; the robust running mean of its square (values beyond
// 9× the current estimate are clipped there) divided by that factor is σ².
// A measurement more than max_gap_s after the previous restarts the triple
// (the estimate is kept). Value type.
class CentroidNoise {
 public:
  void Add(TimeNs t, const Eigen::Vector2d& px, double max_gap_s);
  void Reset() { *this = CentroidNoise{}; }
  int samples() const { return samples_; }
  // One-sigma noise per axis, pixels (0 until kMinSamples samples).
  double sigma_px() const;
  static constexpr int kMinSamples = 6;

 private:
  int have_ = 0;  // measurements in the current triple (0..2)
  TimeNs t_[2] = {0, 0};
  Eigen::Vector2d p_[2] = {{0, 0}, {0, 0}};
  int samples_ = 0;
  double var_ = 0;  // running estimate of σ²
};

// Online long-run one-sigma noise of the same sequence: the σ to give a
// filter that averages many successive measurements as if independent, so
// that the error it claims for their average is right. For noise correlated
// from measurement to measurement (a compression block, a segmentation
// error that lasts a second) it is σ²·Σₖρₖ over all lags, larger than the
// second differences see; for white noise it is σ. Batch means: the
// measurements are averaged in blocks of kBlock (mean time, mean position);
// the third divided difference of four successive block means is zero for
// motion up to constant acceleration, and its variance is σ_lr²/kBlock
// times the sum of its squared coefficients. Robust running mean of that
// as in CentroidNoise; a measurement more than max_gap_s after the
// previous starts the blocks again (the estimate is kept). Value type.
class LongRunNoise {
 public:
  void Add(TimeNs t, const Eigen::Vector2d& px, double max_gap_s);
  void Reset() { *this = LongRunNoise{}; }
  int samples() const { return samples_; }
  // One-sigma long-run noise per axis, pixels (0 until kMinSamples).
  double sigma_px() const;
  static constexpr int kBlock = 24;
  static constexpr int kMinSamples = 6;  // per-axis samples: three differences

 private:
  TimeNs t_last_ = 0;
  TimeNs t_ref_ = 0;  // block times are seconds after this
  int n_ = 0;         // measurements in the current block
  double t_sum_ = 0;
  Eigen::Vector2d p_sum_{0, 0};
  int blocks_ = 0;  // block means held (0..4), oldest first
  double bt_[4] = {0, 0, 0, 0};
  Eigen::Vector2d bp_[4] = {{0, 0}, {0, 0}, {0, 0}, {0, 0}};
  int samples_ = 0;
  double var_ = 0;
};

// The gap k for the next frame: one step towards keeping the predicted
// motion over k frames within [gap_min_separation_px, gap_max_separation_px].
int AdaptFrameGap(int k, double motion_px_per_frame, const TrackerOptions& opts);

// Midpoint of two stamps, exact in integer nanoseconds (rounded down).
inline TimeNs MidpointTime(TimeNs older, TimeNs newer) { return older + (newer - older) / 2; }

// ---------------------------------------------------------------------------

// Tracks one camera's departing aircraft. Not thread-safe: one thread calls
// Process. Keeps references (not copies) to the last frame_gap_max frames'
// planes, so the producer must not write to a plane after handing it over.
class Tracker {
 public:
  // Throws ConfigError on invalid options or image size.
  Tracker(camera::ImageSize image, const TrackerOptions& opts);
  ~Tracker();
  Tracker(Tracker&&) noexcept;
  Tracker& operator=(Tracker&&) noexcept;

  // Frames must come in increasing index and UTC order; a frame of another
  // size than `image`, of another type than CV_8UC1, or out of order →
  // InputError naming both. Returns the observation this frame produced
  // (detected or coasting), or nullopt. Observations are stamped at the
  // midpoint of the two frames differenced; `frame` is the newer frame. A
  // kDetected observation carries the measured centroid (not the filtered
  // one), the blob's area and box; a kCoasting one the Kalman prediction at
  // that stamp, area 0 and an empty box.
  std::optional<io::Observation2d> Process(const video::Frame& frame);

  const TrackerStats& stats() const;
  bool tracking() const;
  int frame_gap() const;  // the k the next frame will be differenced with
  const TrackerOptions& options() const;

  // For MultiTracker. The box of the running track's latest measurement at
  // its current position (nullopt when not tracking).
  std::optional<io::PixelBox> track_box() const;
  // The running track's filtered velocity, px/s (nullopt when not tracking).
  std::optional<Eigen::Vector2d> track_velocity_px_s() const;
  // Candidates whose centroid lies inside one of these boxes start no
  // hypothesis here (another tracker follows what is there).
  void SetExclusions(std::vector<io::PixelBox> boxes);
  // Off: while not tracking, frames only keep the history and the
  // background model fresh; no acquisition (hypotheses are cleared).
  void SetAcquiring(bool on);
  // Ends the running track (another tracker follows the same target).
  void DropTrack();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Several objects per camera: up to TrackerOptions::max_tracks Trackers, each
// following one. The lowest-numbered idle tracker acquires, away from the
// boxes the others track, so a bird, a landing aircraft on the parallel
// runway or a pole that camera shake moves cannot keep the departure from
// being found; the stereo fusion decides which of them is the departure
// (fusion/association.hpp). Two tracks that keep following the same object
// (each centre inside the other's box, at one velocity, for
// kDuplicateFrames frames) are merged: the younger ends. Objects that cross
// move at different velocities and keep their tracks. Each observation carries its track's id
// (Observation2d::track; ids count up from 0 per camera). Its observations come out in time order:
// a silhouette is stamped at its frame, a difference blob at the midpoint of the pair it comes
// from, so they are held until no track can produce an earlier stamp. Not thread-safe; frames as
// for Tracker.
class MultiTracker {
 public:
  // Throws ConfigError on invalid options or image size.
  MultiTracker(camera::ImageSize image, const TrackerOptions& opts);
  ~MultiTracker();
  MultiTracker(MultiTracker&&) noexcept;
  MultiTracker& operator=(MultiTracker&&) noexcept;

  // The observations this frame releases, in time order. Errors as
  // Tracker::Process.
  std::vector<io::Observation2d> Process(const video::Frame& frame);
  // What is still held (at the end of the stream), in time order.
  std::vector<io::Observation2d> Flush();

  TrackerStats stats() const;  // summed over the trackers; frames counted once
  int tracking() const;        // tracks running now
  // The stamp no observation released from now on precedes (the minimum of
  // TimeNs before the frame period is known): lets a consumer that merges
  // cameras by time move on while this camera sees nothing.
  TimeNs watermark() const;
  static constexpr int kDuplicateFrames = 5;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace deptrack::track
