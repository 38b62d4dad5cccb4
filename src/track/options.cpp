// TrackerOptions: Validate and the [tracker] TOML table reader. Messages name
// the file, line and key so that an installer can fix the file without
// reading code (the same style as the site file loader).

#include <fmt/format.h>
#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <string_view>

#include "core/toml_reader.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/track/tracker.hpp"

namespace deptrack::track {
namespace {

const EnumNames<SearchMode> kSearchNames = {{"window", SearchMode::kWindow},
                                            {"full_frame", SearchMode::kFullFrame}};
const EnumNames<StartRegion> kStartRegionNames = {{"side", StartRegion::kSide},
                                                  {"rect", StartRegion::kRect},
                                                  {"full_frame", StartRegion::kFullFrame}};
const EnumNames<StartSide> kSideNames = {{"left", StartSide::kLeft}, {"right", StartSide::kRight}};
const EnumNames<CentroidMode> kCentroidNames = {{"binary", CentroidMode::kBinary},
                                                {"intensity", CentroidMode::kIntensity}};

// The first broken rule of a TrackerOptions: the key a person would change
// and the message naming it.
struct Problem {
  std::string key;
  std::string message;
};

// Collects the first failed check; later checks are skipped. Bounds are
// inclusive unless `open_low` (then lo < v); NaN and infinity always fail.
class Checker {
 public:
  void Real(std::string_view key, double v, double lo, double hi, std::string_view unit,
            bool open_low = false) {
    if (problem_) return;
    const bool ok = std::isfinite(v) && (open_low ? v > lo : v >= lo) && v <= hi;
    if (!ok) {
      Fail(key, fmt::format("{} = {} must be in {}{}, {}]{}{}", key, v, open_low ? "(" : "[", lo,
                            hi, unit.empty() ? "" : " ", unit));
    }
  }
  void Int(std::string_view key, long long v, long long lo, long long hi,
           std::string_view unit = "") {
    if (problem_) return;
    if (v < lo || v > hi) {
      Fail(key, fmt::format("{} = {} must be in [{}, {}]{}{}", key, v, lo, hi,
                            unit.empty() ? "" : " ", unit));
    }
  }
  void Require(bool ok, std::string_view key, const std::string& message) {
    if (!problem_ && !ok) Fail(key, message);
  }
  const std::optional<Problem>& problem() const { return problem_; }

 private:
  void Fail(std::string_view key, std::string message) {
    problem_ = Problem{std::string(key), std::move(message)};
  }
  std::optional<Problem> problem_;
};

// Valid ranges of the tracker options (README "Valid ranges"). Pixel
// distances and image coordinates are bounded by the largest image side a
// site may have (16384 px), areas by the largest image.
constexpr int kMaxSidePx = 16384;
constexpr double kMaxSide = kMaxSidePx;
constexpr double kMaxAreaPx = kMaxSide * kMaxSide;

std::optional<Problem> Check(const TrackerOptions& o) {
  Checker c;
  c.Int("frame_gap", o.frame_gap, 1, 1000, "frames");
  c.Int("frame_gap_max", o.frame_gap_max, o.frame_gap, 1000, "frames (from frame_gap)");
  c.Real("gap_min_separation_px", o.gap_min_separation_px, 0, kMaxSide, "px", true);
  c.Require(std::isfinite(o.gap_max_separation_px) &&
                o.gap_max_separation_px > o.gap_min_separation_px &&
                o.gap_max_separation_px <= kMaxSide,
            "gap_max_separation_px",
            fmt::format("gap_max_separation_px = {} must exceed gap_min_separation_px = {} and be "
                        "at most {} px",
                        o.gap_max_separation_px, o.gap_min_separation_px, kMaxSidePx));
  c.Int("diff_low_gray", o.diff_low_gray, 1, 255, "grey levels");
  c.Int("diff_high_gray", o.diff_high_gray, o.diff_low_gray, 255,
        "grey levels (from diff_low_gray)");
  // Even kernels have no centre pixel: open and close would shift the blob
  // by half a pixel and bias the centroid.
  c.Require(o.open_kernel_px >= 1 && o.open_kernel_px <= 31 && o.open_kernel_px % 2 == 1,
            "open_kernel_px",
            fmt::format("open_kernel_px = {} must be odd, 1 to 31", o.open_kernel_px));
  c.Require(o.close_kernel_px >= 1 && o.close_kernel_px <= 31 && o.close_kernel_px % 2 == 1,
            "close_kernel_px",
            fmt::format("close_kernel_px = {} must be odd, 1 to 31", o.close_kernel_px));
  c.Int("start_side_width_px", o.start_side_width_px, 1, kMaxSidePx, "px");
  c.Int("start_row_top_px", o.start_row_top_px, 0, kMaxSidePx - 1, "px");
  c.Int("start_row_bottom_px", o.start_row_bottom_px, o.start_row_top_px + 1LL, kMaxSidePx,
        "px (above start_row_top_px)");
  c.Int("start_rect_x_px", o.start_rect_x_px, 0, kMaxSidePx - 1, "px");
  c.Int("start_rect_y_px", o.start_rect_y_px, 0, kMaxSidePx - 1, "px");
  c.Int("start_rect_width_px", o.start_rect_width_px, 1, kMaxSidePx, "px");
  c.Int("start_rect_height_px", o.start_rect_height_px, 1, kMaxSidePx, "px");
  c.Real("window_margin_px", o.window_margin_px, 0, kMaxSide, "px");
  c.Real("window_sigma", o.window_sigma, 0, 100, "sigmas");
  c.Real("window_coast_growth_px", o.window_coast_growth_px, 0, 1000, "px per frame");
  c.Real("max_area_px", o.max_area_px, 0, kMaxAreaPx, "px", true);
  c.Real("acquire_min_area_px", o.acquire_min_area_px, 0, o.max_area_px, "px (to max_area_px)",
         true);
  c.Real("track_min_area_px", o.track_min_area_px, 0, o.max_area_px, "px (to max_area_px)", true);
  c.Real("merge_gap_px", o.merge_gap_px, 0, 1000, "px");
  c.Real("lobe_pair_max_px", o.lobe_pair_max_px, 0, kMaxSide, "px");
  c.Real("gate_chi2", o.gate_chi2, 0, 1000, "", true);
  c.Real("max_lobe_imbalance", o.max_lobe_imbalance, 0, 1, "", true);
  c.Real("max_area_ratio", o.max_area_ratio, 1, 1000, "", true);
  c.Real("silhouette_sigma", o.silhouette_sigma, 0, 100, "sigmas", true);
  c.Int("silhouette_margin_px", o.silhouette_margin_px, 2, 1000, "px");
  c.Real("silhouette_min_area_px", o.silhouette_min_area_px, 0, o.max_area_px,
         "px (to max_area_px)");
  c.Int("background_scale", o.background_scale, 1, 64, "");
  c.Real("background_rate", o.background_rate, 0, 1, "", true);
  c.Int("background_diff_gray", o.background_diff_gray, 1, 255, "grey levels");
  c.Real("background_min_area_px", o.background_min_area_px, 1, o.max_area_px,
         "px (to max_area_px)");
  c.Int("background_warmup_frames", o.background_warmup_frames, 1, 100000, "frames");
  c.Real("min_noise_px", o.min_noise_px, 0, 100, "px", true);
  c.Real("accel_noise_px_s2", o.accel_noise_px_s2, 0, 1e6, "px/s²", true);
  c.Real("measurement_noise_px", o.measurement_noise_px, 0, 100, "px", true);
  c.Int("confirm_hits", o.confirm_hits, 2, 32, "detections");
  c.Int("confirm_window", o.confirm_window, o.confirm_hits, 32, "frames (from confirm_hits)");
  c.Real("max_speed_px_per_frame", o.max_speed_px_per_frame, 0, kMaxSide, "px", true);
  c.Require(std::isfinite(o.min_speed_px_per_frame) && o.min_speed_px_per_frame >= 0 &&
                o.min_speed_px_per_frame < o.max_speed_px_per_frame,
            "min_speed_px_per_frame",
            fmt::format("min_speed_px_per_frame = {} must be in [0, max_speed_px_per_frame = {})",
                        o.min_speed_px_per_frame, o.max_speed_px_per_frame));
  c.Real("max_vertical_ratio", o.max_vertical_ratio, 0, 1000, "", true);
  c.Int("max_coast_frames", o.max_coast_frames, 0, 100000, "frames");
  c.Real("end_area_px", o.end_area_px, 0, o.max_area_px, "px (to max_area_px)");
  c.Int("end_frames", o.end_frames, 1, 100000, "detections");
  c.Int("max_tentatives", o.max_tentatives, 1, 1000, "hypotheses");
  c.Int("max_tracks", o.max_tracks, 1, 8, "tracks");
  c.Int("illumination_grid_step_px", o.illumination_grid_step_px, 1, kMaxSidePx, "px");
  c.Real("illumination_jump_gray", o.illumination_jump_gray, 0, 255, "grey levels", true);
  c.Real("max_changed_fraction", o.max_changed_fraction, 0, 1, "", true);
  return c.problem();
}

}  // namespace

std::string TrackerOptions::Validate() const {
  const auto problem = Check(*this);
  return problem ? problem->message : "";
}

TrackerOptions TrackerOptionsFromToml(const toml::table& table, const std::string& where,
                                      toml::table* effective, const TrackerOptions& start) {
  TrackerOptions o = start;
  TomlOptionReader r(table, where, "tracker");
  r.EchoTo(effective);
  r.Int("frame_gap", o.frame_gap);
  r.Bool("adaptive_gap", o.adaptive_gap);
  r.Int("frame_gap_max", o.frame_gap_max);
  r.Number("gap_min_separation_px", o.gap_min_separation_px);
  r.Number("gap_max_separation_px", o.gap_max_separation_px);
  r.Int("diff_low_gray", o.diff_low_gray);
  r.Int("diff_high_gray", o.diff_high_gray);
  r.Bool("open", o.open);
  r.Int("open_kernel_px", o.open_kernel_px);
  r.Bool("close", o.close);
  r.Int("close_kernel_px", o.close_kernel_px);
  r.Enum("search", o.search, kSearchNames);
  r.Enum("start_region", o.start_region, kStartRegionNames);
  r.Enum("start_side", o.start_side, kSideNames);
  r.Int("start_side_width_px", o.start_side_width_px);
  r.Int("start_row_top_px", o.start_row_top_px);
  r.Int("start_row_bottom_px", o.start_row_bottom_px);
  r.Int("start_rect_x_px", o.start_rect_x_px);
  r.Int("start_rect_y_px", o.start_rect_y_px);
  r.Int("start_rect_width_px", o.start_rect_width_px);
  r.Int("start_rect_height_px", o.start_rect_height_px);
  r.Number("window_margin_px", o.window_margin_px);
  r.Number("window_sigma", o.window_sigma);
  r.Number("window_coast_growth_px", o.window_coast_growth_px);
  r.Number("acquire_min_area_px", o.acquire_min_area_px);
  r.Number("track_min_area_px", o.track_min_area_px);
  r.Number("max_area_px", o.max_area_px);
  r.Number("merge_gap_px", o.merge_gap_px);
  r.Number("lobe_pair_max_px", o.lobe_pair_max_px);
  r.Number("gate_chi2", o.gate_chi2);
  r.Enum("centroid", o.centroid, kCentroidNames);
  r.Number("max_lobe_imbalance", o.max_lobe_imbalance);
  r.Number("max_area_ratio", o.max_area_ratio);
  r.Bool("silhouette", o.silhouette);
  r.Number("silhouette_sigma", o.silhouette_sigma);
  r.Int("silhouette_margin_px", o.silhouette_margin_px);
  r.Number("silhouette_min_area_px", o.silhouette_min_area_px);
  r.Bool("silhouette_follow", o.silhouette_follow);
  r.Bool("background", o.background);
  r.Int("background_scale", o.background_scale);
  r.Number("background_rate", o.background_rate);
  r.Int("background_diff_gray", o.background_diff_gray);
  r.Number("background_min_area_px", o.background_min_area_px);
  r.Int("background_warmup_frames", o.background_warmup_frames);
  r.Bool("measured_noise", o.measured_noise);
  r.Number("min_noise_px", o.min_noise_px);
  r.Number("accel_noise_px_s2", o.accel_noise_px_s2);
  r.Number("measurement_noise_px", o.measurement_noise_px);
  r.Int("confirm_hits", o.confirm_hits);
  r.Int("confirm_window", o.confirm_window);
  r.Number("max_speed_px_per_frame", o.max_speed_px_per_frame);
  r.Number("min_speed_px_per_frame", o.min_speed_px_per_frame);
  r.Number("max_vertical_ratio", o.max_vertical_ratio);
  r.Int("max_coast_frames", o.max_coast_frames);
  r.Number("end_area_px", o.end_area_px);
  r.Int("end_frames", o.end_frames);
  r.Int("max_tentatives", o.max_tentatives);
  r.Int("max_tracks", o.max_tracks);
  r.Int("illumination_grid_step_px", o.illumination_grid_step_px);
  r.Number("illumination_jump_gray", o.illumination_jump_gray);
  r.Bool("illumination_compensation", o.illumination_compensation);
  r.Number("max_changed_fraction", o.max_changed_fraction);
  r.RejectUnknown();
  if (const auto problem = Check(o)) r.FailAt(problem->key, problem->message);
  return o;
}

TrackerOptions LoadTrackerOptions(const std::string& path) {
  return TrackerOptionsFromText(files::ReadTextFile(path, "tracker options file",
                                                    files::kMaxConfigBytes, files::Kind::kConfig),
                                path);
}

TrackerOptions TrackerOptionsFromText(const std::string& text, const std::string& source_name) {
  const toml::table doc = ParseTomlConfig(text, source_name);
  const auto* table = doc["tracker"].as_table();
  if (!table) throw ConfigError(source_name + ": no [tracker] table");
  return TrackerOptionsFromToml(*table, source_name);
}

}  // namespace deptrack::track
