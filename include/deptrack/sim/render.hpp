#pragma once
// What a camera would record of a simulated departure: a sky with a
// vertical gradient above the horizon, a static grass texture below it, the
// aircraft as a dark anti-aliased silhouette (its body model projected by
// the camera, so size and aspect follow the range by themselves), sensor
// noise, and optional hard cases (clouds, an illumination step, birds,
// camera shake, a second aircraft, an occluding pole). Every frame comes
// with its exact truth: the centroid and area of the silhouette as it
// appears in the image.
//
// Silhouette rasterisation: each body part is a convex solid, so its image
// is the convex hull of its projected vertices. Each pixel row is cut into
// `subsamples` sub-rows; on each, the union of the parts' spans is computed
// exactly in x. That gives coverage (anti-aliasing) and the truth moments
// without whole-frame supersampling.
//
// Thread-compatible: a SceneRenderer may be used from one thread at a time;
// distinct renderers are independent.

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "deptrack/camera/camera.hpp"
#include "deptrack/core/time.hpp"
#include "deptrack/sim/aircraft.hpp"
#include "deptrack/sim/flight.hpp"
#include "deptrack/video/stamps.hpp"

namespace deptrack::sim {

struct RenderOptions {
  // Sensor noise per pixel and channel, gray levels. Drawn once per renderer
  // into a table; each frame adds a window of it at a random offset.
  double noise_sigma_gray = 2.0;
  // The sensor's temporal behaviour beyond white noise, all off by default:
  double row_noise_sigma_gray = 0.0;      // per-row offset redrawn every frame (readout banding)
  double fixed_pattern_sigma_gray = 0.0;  // per-pixel offset, fixed for the whole video
  double gain_flicker_sigma = 0.0;        // per-frame global gain jitter (auto exposure), fraction
  // Colours, BGR.
  cv::Vec3b sky_horizon_bgr{228, 222, 214};  // pale haze at the horizon
  cv::Vec3b sky_high_bgr{208, 170, 128};     // bluer sky 10° up
  cv::Vec3b ground_bgr{72, 112, 98};         // grass
  cv::Vec3b aircraft_bgr{72, 76, 80};        // underside against the sky
  // Shading: when set, the aircraft's colour runs from this at the top row
  // of its silhouette to aircraft_bgr at the bottom (sunlit upper surfaces
  // over a shadowed belly, or the reverse), so the silhouette is not flat.
  std::optional<cv::Vec3b> aircraft_top_bgr;
  // Apparent elevation of the ground line (distant trees, terrain), degrees;
  // 0 = the geometric horizon.
  double horizon_elevation_deg = 0.0;
  int subsamples = 8;            // sub-rows per pixel row of a silhouette (1..64)
  std::uint64_t scene_seed = 7;  // ground texture and the layout of the hard cases
  double max_range_m = 20000.0;  // aircraft farther than this are not drawn

  // Hard cases, all off by default.
  bool clouds = false;  // soft bright/dark blobs drifting across the sky
  double cloud_drift_px_s = 3.0;
  double cloud_contrast_gray = 16.0;  // peak brightness change of a blob
  int cloud_count = 12;
  bool illumination_step = false;          // global gain step (a cloud over the sun, auto-exposure)
  double illumination_step_time_s = 20.0;  // video time of the step, s
  double illumination_gain = 0.82;         // gain after the step
  int bird_count = 0;                      // small fast dark blobs crossing the image
  double bird_speed_px_s = 120.0;          // mean image speed of a bird
  double shake_sigma_px = 0.0;             // per-frame random image translation, σ px
  // A second aircraft (e.g. on a parallel runway), drawn when the frame's
  // time lies within its track; not part of the frame truth.
  std::vector<StateEnu> second_track;
  AircraftType second_aircraft;  // default: a 737
  // A fixed opaque region in front of everything (a pole, a tree): a convex
  // polygon in pixels; empty = none. Occluded silhouette is not in the truth.
  std::vector<Eigen::Vector2d> occluder_px;
  cv::Vec3b occluder_bgr{40, 46, 52};

  std::string Validate() const;  // empty when valid, else names the field
};

struct AircraftPose {
  Eigen::Vector3d p_enu_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_enu_mps = Eigen::Vector3d::Zero();
  // Nose direction while the aircraft stands still (|v| < 0.5 m/s).
  Eigen::Vector3d forward_hint_enu = Eigen::Vector3d::UnitY();
};

struct SceneState {
  TimeNs t = 0;                      // true (GPS) time of the exposure
  double video_time_s = 0;           // since the first frame: drives clouds, birds, the step
  AircraftType aircraft;             // the tracked aircraft's type
  std::optional<AircraftPose> pose;  // nullopt: no aircraft in the scene
};

// The truth of one frame: the tracked aircraft's silhouette as recorded
// (inside the image, minus the occluder, moved by the shake).
struct FrameTruth {
  bool visible = false;  // some silhouette inside the image and not occluded
  Eigen::Vector2d centroid_px{0, 0};
  double area_px = 0.0;             // visible silhouette area, pixels
  double unoccluded_area_px = 0.0;  // silhouette inside the image before the occluder
  bool whole = false;  // all of the silhouette is inside the image and nothing hides it
  std::optional<Eigen::Vector2d> reference_px;  // projection of the trajectory point
  Eigen::Vector2d shake_px{0, 0};               // image translation applied this frame
  double range_m = 0.0;                         // camera → aircraft
  // The second aircraft (a distractor), when one is drawn in this frame.
  bool second_visible = false;
  Eigen::Vector2d second_centroid_px{0, 0};
};

struct RenderedFrame {
  cv::Mat image;  // CV_8UC3 BGR
  FrameTruth truth;
};

// Holds what is static for one camera and one video (the background, the
// cloud field, the layout of birds); Render() draws one frame. The frame's
// randomness (noise, shake) comes from `rng`.
class SceneRenderer {
 public:
  // Throws ConfigError when the options are invalid or the image is empty.
  SceneRenderer(const camera::Camera& camera, camera::ImageSize size, RenderOptions options);
  RenderedFrame Render(const SceneState& state, std::mt19937_64& rng) const;
  const cv::Mat& background() const { return background_; }
  // Image row of the ground line at column u (may be outside the image).
  double HorizonRow(double u_px) const;

 private:
  struct Bird {
    double y0_px, speed_px_s, slope, phase_px, period_px, radius_px;
  };
  const camera::Camera& camera_;
  camera::ImageSize size_;
  RenderOptions o_;
  cv::Mat background_;   // CV_8UC3 sky + ground
  cv::Mat cloud_field_;  // CV_32FC1, 2× image width, periodic in x; sky only
  cv::Mat sky_mask_;     // CV_32FC1, 1 in the sky
  cv::Mat noise_table_;  // CV_16SC1, rounded N(0, σ²), a little over one frame long
  std::vector<Bird> birds_;
  std::vector<ConvexPart> second_body_;
  Eigen::Vector3d elevation_plane_{0, 0, 0};  // elevation (deg) ≈ a + b u + c v
};

// One frame, pure: builds a SceneRenderer and renders. For a video, keep a
// SceneRenderer instead (the background is built once).
RenderedFrame RenderFrame(const camera::Camera& camera, camera::ImageSize size,
                          const SceneState& state, const RenderOptions& options,
                          std::mt19937_64& rng);

// Bounds of one rendered video (VideoOptions::Validate, RenderVideo).
inline constexpr double kMaxVideoDurationS = 86400.0;
inline constexpr double kMaxVideoFrames = 1e6;

struct VideoOptions {
  double frame_rate_hz = 15.0;  // 0.1 .. 1000 Hz
  TimeNs first_frame_t = 0;     // true time of frame 0; 0 = the track's first state
  double duration_s = 0.0;      // rendered length, s; <= 0 = to the end of the track
  // The camera clock runs clock_offset_s behind GPS: a frame exposed at true
  // time t carries the stamp t − offset (as sim::ObservationOptions).
  double clock_offset_s = 0.0;
  std::string codec = "mjpg";  // "mjpg" (.avi, Motion JPEG) or "h264" (.mp4, FFmpeg)
  int jpeg_quality = 90;       // MJPEG quality, 1..100
  RenderOptions render;
  std::uint64_t seed = 1;  // per-frame noise and shake
  std::string Validate() const;
};

struct RenderedVideo {
  std::string video_path;
  std::string stamps_path;
  std::vector<video::FrameStamp> frames;  // stamp (camera clock) and truth per frame
  std::vector<FrameTruth> truth;          // full truth per frame
  double render_ms_per_frame = 0.0;       // rendering only (not encoding)
  double total_ms_per_frame = 0.0;        // rendering + encoding + writing
};

// Renders the track as the camera records it and writes the video and
// `<video_path>.stamps.csv` (with truth columns). Throws InputError naming
// the path and codec when the writer cannot be opened (e.g. no H.264
// encoder in this OpenCV/FFmpeg), ConfigError for invalid options.
RenderedVideo RenderVideo(const camera::Camera& camera, camera::ImageSize size,
                          const std::vector<StateEnu>& states, const AircraftType& aircraft,
                          const VideoOptions& options, const std::string& video_path);

// Whether this build can write `codec` ("mjpg", "h264"): opens a writer on a
// scratch file. Returns an empty string when it can, else the reason.
std::string CodecUnavailableReason(const std::string& codec);

}  // namespace deptrack::sim
