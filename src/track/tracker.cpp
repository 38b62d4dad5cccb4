// The per-camera tracker: frame history, acquisition (M-of-N confirmation of
// tentative tracks in the start region), window tracking with the Kalman
// gate, coasting, the end of a track, and illumination skips. The image
// stages are in detect.cpp, the motion model in kalman.cpp.

#include "deptrack/track/tracker.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <deque>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "deptrack/core/error.hpp"

namespace deptrack::track {
namespace {

// Mean grey level on a sparse grid: a frame-wide brightness measure that
// costs 1/step² of the frame.
double SparseMean(const cv::Mat& plane, int step) {
  const int y_start = std::min(step / 2, plane.rows - 1);
  const int x_start = std::min(step / 2, plane.cols - 1);
  std::int64_t sum = 0;
  std::int64_t n = 0;
  for (int y = y_start; y < plane.rows; y += step) {
    const uchar* row = plane.ptr<uchar>(y);
    for (int x = x_start; x < plane.cols; x += step) {
      sum += row[x];
      ++n;
    }
  }
  return n > 0 ? static_cast<double>(sum) / static_cast<double>(n) : 0.0;
}

cv::Rect StartRect(camera::ImageSize image, const TrackerOptions& o) {
  const cv::Rect whole(0, 0, image.width, image.height);
  switch (o.start_region) {
    case StartRegion::kFullFrame:
      return whole;
    case StartRegion::kRect:
      return cv::Rect(o.start_rect_x_px, o.start_rect_y_px, o.start_rect_width_px,
                      o.start_rect_height_px) &
             whole;
    case StartRegion::kSide:
      break;
  }
  const int width = std::min(o.start_side_width_px, image.width);
  const int x = o.start_side == StartSide::kLeft ? 0 : image.width - width;
  return cv::Rect(x, o.start_row_top_px, width, o.start_row_bottom_px - o.start_row_top_px) & whole;
}

// Hits among the last `window` frames of a history bit register (bit 0 = now).
int Hits(std::uint32_t history, int window) {
  const std::uint32_t mask = window >= 32 ? ~0u : ((1u << window) - 1u);
  return std::popcount(history & mask);
}

// Weight of the newest detection in the track's smoothed area: a few
// frames' memory, so k steps and slow range changes pass the area gate.
constexpr double kAreaSmoothing = 0.3;
// Box dimensions jitter by a pixel each side with the threshold.
constexpr double kBoxSlackPx = 2.0;

}  // namespace

struct Tracker::Impl {
  struct Past {
    std::int64_t index = 0;
    TimeNs utc = 0;
    cv::Mat plane;
    double mean_gray = 0;
  };
  // An unconfirmed hypothesis during acquisition.
  struct Tentative {
    PixelKalman kf;
    std::uint32_t history = 1;  // bit i set: detected i frames ago
    int age_frames = 1;
    Blob last;
    TimeNs last_t = 0;
  };

  Impl(camera::ImageSize image_in, const TrackerOptions& opts_in)
      : image(image_in), opts(opts_in), detector(opts_in), k(opts_in.frame_gap) {}

  camera::ImageSize image;
  TrackerOptions opts;
  TrackerStats stats;
  BlobDetector detector;
  cv::Rect start_rect;
  std::deque<Past> ring;  // the last frame_gap_max + 1 frames, oldest first
  int k;                  // current frame gap
  bool have_last = false;
  std::int64_t last_index = 0;
  TimeNs last_utc = 0;

  // Confirmed track.
  bool tracking = false;
  PixelKalman kf;
  Blob last_blob;
  int misses = 0;     // consecutive frames without a detection
  int coast_run = 0;  // consecutive coasted frames for any reason (misses, illumination)
  int small_run = 0;  // consecutive detections below end_area_px
  int track_detections = 0;
  double area_smoothed_px = 0;   // exponential average of the detections' areas
  io::PixelBox last_silhouette;  // box of the last silhouette measured (empty: none)
  Eigen::Vector2d last_silhouette_px{0, 0};
  double last_silhouette_area_px = 0;
  static constexpr std::int64_t kSilhouetteMemoryFrames = 5;
  std::int64_t last_silhouette_frame = 0;

  std::vector<Tentative> tentatives;
  // Boxes of other hypotheses' tracks (Tracker::SetExclusions): candidates
  // whose centroid lies inside one are not this tracker's to start.
  std::vector<io::PixelBox> exclusions;
  bool acquiring = true;  // Tracker::SetAcquiring
  // Hypotheses started from the background model's silhouettes (stamped at
  // their frame's time, not at a pair's midpoint).
  std::vector<Tentative> sil_tentatives;

  // Background model (TrackerOptions::background), at 1/scale resolution.
  cv::Mat bg_small, bg_model, bg_diff, bg_abs, bg_fg, bg_update, bg_labels, bg_stats, bg_cents;
  cv::Mat fg_labels, fg_stats, fg_cents;  // WithForeground's scratch
  // The full-resolution reference (UpdateReference) and its scratch.
  cv::Mat bg_ref, bg_ref_small, bg_ref_mask, bg_ref_still;
  // Model pixels where the reference is known to hold the scene (255): set
  // where a frame is copied in; clear at first (the first frame may hold
  // the aircraft) and around where a track is confirmed (the model may have
  // learned an aircraft lined up there before it moved).
  cv::Mat bg_ref_clean;
  int bg_frames = 0;
  std::int64_t bg_updates = 0;
  std::vector<Blob> sil_candidates;

  // Measured centroid noise, per kind of measurement: frame to frame (the
  // tracker's own filter), and long-run (reported; see LongRunNoise).
  CentroidNoise sil_noise, blob_noise;
  LongRunNoise sil_long, blob_long;

  void Check(const video::Frame& f) const {
    if (f.plane.empty() || f.plane.type() != CV_8UC1) {
      throw InputError(fmt::format(
          "tracker: frame {}: the image plane must be 8-bit single-channel (CV_8UC1), not {}",
          f.index, f.plane.empty() ? std::string("empty") : cv::typeToString(f.plane.type())));
    }
    if (f.plane.cols != image.width || f.plane.rows != image.height) {
      throw InputError(
          fmt::format("tracker: frame {} is {}x{} but the tracker was set up for {}x{}", f.index,
                      f.plane.cols, f.plane.rows, image.width, image.height));
    }
    if (have_last && f.index <= last_index) {
      throw InputError(fmt::format(
          "tracker: frame index {} after {}: frames must come in increasing index order", f.index,
          last_index));
    }
    if (have_last && f.utc <= last_utc) {
      throw InputError(fmt::format(
          "tracker: frame {} has UTC stamp {} ns, not after frame {}'s {} ns: stamps must increase",
          f.index, f.utc, last_index, last_utc));
    }
  }

  bool Excluded(const Eigen::Vector2d& px) const {
    return std::any_of(exclusions.begin(), exclusions.end(),
                       [&](const io::PixelBox& b) { return b.Contains(px); });
  }

  // The box of the track's latest measurement (its silhouette when that is
  // recent, else its difference blob) centred on the filter's position.
  std::optional<io::PixelBox> TrackBox() const {
    if (!tracking) return std::nullopt;
    const bool sil = !last_silhouette.empty() && last_index - last_silhouette_frame <= k;
    const io::PixelBox& b = sil ? last_silhouette : last_blob.bbox;
    const Eigen::Vector2d p = kf.position_px();
    const int w = std::max(b.width, 1), h = std::max(b.height, 1);
    return io::PixelBox{static_cast<int>(std::lround(p.x() - 0.5 * w)),
                        static_cast<int>(std::lround(p.y() - 0.5 * h)), w, h};
  }

  // Seconds per frame index step, from the stamps in the history.
  double FramePeriodS() const {
    const Past& a = ring.front();
    const Past& b = ring.back();
    return ToSeconds(b.utc - a.utc) / static_cast<double>(b.index - a.index);
  }

  double R() const { return opts.measurement_noise_px; }
  // Reported noise: the measured one, bounded below, or 0 (unknown).
  double Reported(const CentroidNoise& n) const {
    if (!opts.measured_noise || n.sigma_px() <= 0) return 0.0;
    return std::max(opts.min_noise_px, n.sigma_px());
  }
  // The reported noise of a measurement that fusion will average over many
  // frames: the long-run one where it is larger (correlated errors).
  double Reported(const CentroidNoise& n, const LongRunNoise& lr) const {
    const double r = Reported(n);  // 0 (unknown) without measured_noise
    return r > 0 ? std::max(r, lr.sigma_px()) : r;
  }
  // The Kalman measurement noise: the measured one once known.
  double MeasuredR(const CentroidNoise& n) const {
    const double r = Reported(n);
    return r > 0 ? r : opts.measurement_noise_px;
  }
  // Successive measurements further apart than this restart the noise's triple.
  double NoiseGapS() const { return 3.5 * FramePeriodS(); }
  // ... and the long-run noise's blocks (their divided differences take
  // the block means' own times, so a short coast does not matter).
  double LongRunGapS() const { return 25.0 * FramePeriodS(); }
  // A difference blob's centroid wanders with the blob's size: for a
  // resolved aircraft the lobes at its ends change shape from pair to pair
  // (the silhouette, not this, is what the track reports).
  double R(const Blob& b) const {
    return std::max(MeasuredR(blob_noise),
                    kBlobCentroidFraction * std::max(b.bbox.width, b.bbox.height));
  }
  static constexpr double kBlobCentroidFraction = 0.03;
  double Q() const { return opts.accel_noise_px_s2; }

  io::Observation2d Observation(TimeNs t, std::int64_t frame, const Eigen::Vector2d& px,
                                const Blob* blob) const {
    io::Observation2d o;
    o.t = t;
    o.frame = frame;
    o.px = px;
    if (blob != nullptr) {
      o.area_px = blob->area_px;
      o.bbox = blob->bbox;
      o.state = io::DetectionState::kDetected;
    } else {
      o.state = io::DetectionState::kCoasting;
    }
    return o;
  }

  // A coasting observation: the prediction. With silhouettes on, every
  // observation is stamped at the newer frame's time (so stamps increase
  // by frame); the prediction is moved there from the pair's midpoint.
  io::Observation2d Coast(const Past& cur, TimeNs t, const PixelKalman& f) const {
    if (!opts.silhouette) return Observation(t, cur.index, f.position_px(), nullptr);
    return Observation(cur.utc, cur.index,
                       f.position_px() + f.velocity_px_s() * ToSeconds(cur.utc - f.time()),
                       nullptr);
  }

  // A box touching the image edge: its blob may go on outside the image,
  // and its centroid is biased inward.
  bool CutByEdge(const io::PixelBox& b) const {
    return b.x <= 0 || b.y <= 0 || b.x + b.width >= image.width || b.y + b.height >= image.height;
  }

  // The last silhouette's box moved so its centroid is at `px`, when there
  // is a recent one.
  std::optional<io::PixelBox> LastSilhouetteAt(const Past& cur, const Eigen::Vector2d& px) const {
    if (last_silhouette.empty() || cur.index - last_silhouette_frame > kSilhouetteMemoryFrames)
      return std::nullopt;
    const int dx = static_cast<int>(std::lround(px.x() - last_silhouette_px.x()));
    const int dy = static_cast<int>(std::lround(px.y() - last_silhouette_px.y()));
    return io::PixelBox{last_silhouette.x + dx, last_silhouette.y + dy, last_silhouette.width,
                        last_silhouette.height};
  }

  std::optional<Silhouette> MeasureSilhouetteIn(const Past& cur, const io::PixelBox& box) {
    const bool recent =
        !last_silhouette.empty() && cur.index - last_silhouette_frame <= kSilhouetteMemoryFrames;
    return MeasureAround(cur, WithForeground(box), recent ? last_silhouette_area_px : 0.0);
  }

  // `box` grown to the background model's foreground parts that overlap it.
  // The silhouette's window then holds all of what is not the static scene
  // there: from a box on a part of a large two-tone aircraft (its bright
  // fin), a window whose sides all lie inside the aircraft would show the
  // same border as a horizon, and only that part would be found.
  io::PixelBox WithForeground(const io::PixelBox& box) {
    if (!BackgroundReady() || bg_fg.empty() || box.empty()) return box;
    const int s = BackgroundScale();
    const cv::Rect small_rect(0, 0, bg_fg.cols, bg_fg.rows);
    const cv::Rect inner =
        cv::Rect(box.x / s, box.y / s, box.width / s + 2, box.height / s + 2) & small_rect;
    if (inner.empty()) return box;
    // Parts are looked for up to 256 px to either side of the box and
    // 128 px above and below it (full-image pixels).
    constexpr int kReachSmallPx = 128;
    const cv::Rect reach =
        cv::Rect(inner.x - kReachSmallPx / s * 2, inner.y - kReachSmallPx / s,
                 inner.width + kReachSmallPx / s * 4, inner.height + kReachSmallPx / s * 2) &
        small_rect;
    const int n =
        cv::connectedComponentsWithStats(bg_fg(reach), fg_labels, fg_stats, fg_cents, 8, CV_32S);
    cv::Rect grown(box.x, box.y, box.width, box.height);
    const cv::Rect inner_local(inner.x - reach.x, inner.y - reach.y, inner.width, inner.height);
    for (int l = 1; l < n; ++l) {
      const cv::Rect part(
          fg_stats.at<int>(l, cv::CC_STAT_LEFT), fg_stats.at<int>(l, cv::CC_STAT_TOP),
          fg_stats.at<int>(l, cv::CC_STAT_WIDTH), fg_stats.at<int>(l, cv::CC_STAT_HEIGHT));
      if ((part & inner_local).empty()) continue;
      grown |=
          cv::Rect((reach.x + part.x) * s, (reach.y + part.y) * s, part.width * s, part.height * s);
    }
    grown &= cv::Rect(0, 0, image.width, image.height);
    return {grown.x, grown.y, grown.width, grown.height};
  }

  // Whether a silhouette's area is within a factor `bound` either way of
  // the track's last silhouette's.
  bool NearLastArea(const Silhouette& sil, double bound) const {
    const double ratio = sil.area_px / last_silhouette_area_px;
    return ratio <= bound && ratio >= 1.0 / bound;
  }

  // The detection observation of a silhouette measured in frame `cur`; one
  // wholly inside the image is remembered for the next frames' windows.
  io::Observation2d SilhouetteObservation(const Past& cur, const Silhouette& sil) {
    if (!CutByEdge(sil.bbox)) {
      last_silhouette = sil.bbox;
      last_silhouette_px = sil.px;
      last_silhouette_area_px = sil.area_px;
      last_silhouette_frame = cur.index;
    }
    io::Observation2d o = Observation(cur.utc, cur.index, sil.px, nullptr);
    o.area_px = sil.area_px;
    o.bbox = sil.bbox;
    o.state = io::DetectionState::kDetected;
    sil_noise.Add(cur.utc, sil.px, NoiseGapS());
    sil_long.Add(cur.utc, sil.px, LongRunGapS());
    o.sigma_px = Reported(sil_noise, sil_long);
    ++stats.silhouette_detections;
    return o;
  }

  // When the difference finds nothing usable (a resolved aircraft's
  // difference breaks into the lobes of its nose, wings and tail), look for
  // the silhouette itself where the last one was, moved to the prediction.
  // Accepted inside the gate and at a consistent size; the Kalman filter is
  // updated with it moved back to the filter's time.
  std::optional<io::Observation2d> SilhouetteAtPrediction(const Past& cur,
                                                          const PixelKalman& pred) {
    if (!opts.silhouette || last_silhouette_area_px <= 0) return std::nullopt;
    const double lead_s = ToSeconds(cur.utc - pred.time());
    const auto box = LastSilhouetteAt(cur, pred.position_px() + pred.velocity_px_s() * lead_s);
    if (!box) return std::nullopt;
    const auto sil = MeasureSilhouetteIn(cur, *box);
    if (!sil || CutByEdge(sil->bbox)) return std::nullopt;
    if (!NearLastArea(*sil, opts.max_area_ratio)) return std::nullopt;
    const Eigen::Vector2d at_t = sil->px - pred.velocity_px_s() * lead_s;
    if (pred.Mahalanobis2(at_t, R()) > opts.gate_chi2) return std::nullopt;
    kf.Update(at_t, R());
    misses = coast_run = 0;
    ++stats.detections;
    return SilhouetteObservation(cur, *sil);
  }

  static constexpr int kPointLikePx = 12;  // a blob this small is centroided as is

  // A detection's observation: the difference blob, re-measured as the
  // silhouette in the newer frame when that is on and clean. The
  // silhouette's window also covers the last silhouette's box: the
  // difference of a slow or turning aircraft can show only a part of it
  // (the fin, a wing tip). No unbiased centroid (a resolved aircraft
  // without a clean silhouette, or one cut by the image edge): that frame
  // coasts instead.
  // `before` is the filter before this blob's update, when the caller has
  // one: a silhouette then replaces the blob as the frame's measurement
  // instead of being added to it.
  io::Observation2d Detection(const Past& cur, TimeNs t, const Blob& blob,
                              const PixelKalman* before = nullptr) {
    auto coast = [&] {
      ++stats.coasted;
      --stats.detections;
      return Coast(cur, t, kf);
    };
    if (opts.silhouette) {
      io::PixelBox box = blob.bbox;
      if (const auto moved = LastSilhouetteAt(cur, blob.px)) {
        const int x0 = std::min(box.x, moved->x), y0 = std::min(box.y, moved->y);
        const int x1 = std::max(box.x + box.width, moved->x + moved->width);
        const int y1 = std::max(box.y + box.height, moved->y + moved->height);
        box = {x0, y0, x1 - x0, y1 - y0};
      }
      if (const auto sil = MeasureSilhouetteIn(cur, box)) {
        if (CutByEdge(sil->bbox)) return coast();
        // With a silhouette earlier in this track, this one must be of its
        // size: the window around a blob can hold something larger (a
        // cloud, the ghost of a scene change, an object the aircraft
        // passes), onto which the filter would be moved. The bound widens
        // by a factor max_area_ratio per kAreaMemoryFrames since that
        // silhouette, as the aircraft's own size changes with its range.
        if (last_silhouette_area_px > 0) {
          constexpr double kAreaMemoryFrames = 60.0;
          const double since = static_cast<double>(cur.index - last_silhouette_frame);
          const double bound = std::pow(opts.max_area_ratio, 1.0 + since / kAreaMemoryFrames);
          if (!NearLastArea(*sil, bound)) return coast();
        }
        if (before != nullptr) kf = *before;
        AdoptSilhouette(cur, sil->px);
        return SilhouetteObservation(cur, *sil);
      }
      if (std::max(blob.bbox.width, blob.bbox.height) > kPointLikePx) return coast();
    }
    if (CutByEdge(blob.bbox)) return coast();
    io::Observation2d o = Observation(t, cur.index, blob.px, &blob);
    blob_noise.Add(t, blob.px, NoiseGapS());
    blob_long.Add(t, blob.px, LongRunGapS());
    o.sigma_px = Reported(blob_noise, blob_long);
    return o;
  }

  // The filter moved to a silhouette measured at frame `cur`: updated with
  // it where it lies inside the gate; else (the first silhouette after
  // difference-blob centroids, which sit on the aircraft's leading and
  // trailing edges, tens of pixels from its centroid when it is resolved)
  // the position is moved onto it, keeping the velocity. The silhouette
  // holds the difference blob the track gated, so this is the same target.
  void AdoptSilhouette(const Past& cur, const Eigen::Vector2d& px) {
    const PixelKalman at = kf.Predicted(cur.utc, Q());
    const double r = MeasuredR(sil_noise);
    kf = at;
    if (at.Mahalanobis2(px, r) <= opts.gate_chi2) {
      kf.Update(px, r);
    } else {
      kf.SetPosition(px);
    }
  }

  // The silhouette path of a running track: the last silhouette's box moved
  // to the prediction at the newer frame's time, measured in that frame
  // alone; accepted inside the gate and at a consistent size. Used for a
  // resolved target, and for a small one creeping under kSlowPxPerFrame (a
  // distant aircraft flying almost along the line of sight), whose
  // difference even frame_gap_max frames apart is a pixel or two.
  static constexpr double kSlowPxPerFrame = 1.0;
  std::optional<io::Observation2d> FollowSilhouette(const Past& cur, double period_s) {
    if (!opts.silhouette || !opts.silhouette_follow || last_silhouette.empty() ||
        last_silhouette_area_px <= 0) {
      return std::nullopt;
    }
    const bool resolved = std::max(last_silhouette.width, last_silhouette.height) > kPointLikePx;
    if (!resolved && kf.velocity_px_s().norm() * period_s >= kSlowPxPerFrame) return std::nullopt;
    const PixelKalman pred = kf.Predicted(cur.utc, Q());
    if (!image.Contains(pred.position_px())) return std::nullopt;
    const auto box = LastSilhouetteAt(cur, pred.position_px());
    if (!box) return std::nullopt;
    const auto sil = MeasureSilhouetteIn(cur, *box);
    if (!sil || CutByEdge(sil->bbox)) return std::nullopt;
    if (!NearLastArea(*sil, opts.max_area_ratio)) return std::nullopt;
    const double r = MeasuredR(sil_noise);
    if (pred.Mahalanobis2(sil->px, r) > opts.gate_chi2) return std::nullopt;
    kf = pred;
    kf.Update(sil->px, r);
    misses = coast_run = 0;
    ++stats.detections;
    const io::Observation2d obs = SilhouetteObservation(cur, *sil);
    small_run = sil->area_px < opts.end_area_px ? small_run + 1 : 0;
    if (small_run >= opts.end_frames) {
      Drop();  // the aircraft faded below end_area_px
    } else {
      AdaptGap(period_s);
    }
    return obs;
  }

  int BackgroundScale() const {
    return std::clamp(std::min({opts.background_scale, image.width / 8, image.height / 8}), 1,
                      opts.background_scale);
  }
  bool BackgroundReady() const {
    return opts.background && opts.silhouette && bg_frames >= opts.background_warmup_frames;
  }

  // Decimates the frame, finds its foreground against the model (after
  // removing the frame-wide offset) and blends the rest into the model.
  // While tracking (or not acquiring) only every 4th frame is used (the
  // model is not needed then, only kept fresh), and the track's window is
  // never blended in.
  void UpdateBackground(const Past& cur) {
    if (!opts.background || !opts.silhouette) return;
    if ((tracking || !acquiring) && cur.index % 4 != 0) return;
    const int s = BackgroundScale();
    const cv::Size small(image.width / s, image.height / s);
    cv::resize(cur.plane(cv::Rect(0, 0, small.width * s, small.height * s)), bg_small, small, 0, 0,
               cv::INTER_AREA);
    if (bg_model.empty()) {
      bg_small.convertTo(bg_model, CV_32F);
      bg_frames = 1;
      return;
    }
    ++bg_frames;
    ++bg_updates;
    cv::subtract(bg_small, bg_model, bg_diff, cv::noArray(), CV_32F);
    // The frame-wide offset (exposure, a thin cloud over everything): the
    // mean difference over the pixels that are not far from the plain mean.
    const double thr = opts.background_diff_gray;
    const double mean0 = cv::mean(bg_diff)[0];
    cv::absdiff(bg_diff, cv::Scalar(mean0), bg_abs);
    cv::compare(bg_abs, cv::Scalar(thr), bg_update, cv::CMP_LT);
    const double offset = cv::countNonZero(bg_update) > 0 ? cv::mean(bg_diff, bg_update)[0] : mean0;
    cv::absdiff(bg_diff, cv::Scalar(offset), bg_abs);
    cv::compare(bg_abs, cv::Scalar(thr), bg_fg, cv::CMP_GE);
    cv::compare(bg_abs, cv::Scalar(thr), bg_update, cv::CMP_LT);
    cv::Rect frozen;  // the track's window, in model pixels: never blended in
    if (tracking) {
      io::PixelBox b = last_silhouette.empty() ? last_blob.bbox : last_silhouette;
      const int grow = std::max(b.width, b.height) / 2 + opts.silhouette_margin_px;
      frozen = cv::Rect((b.x - grow) / s, (b.y - grow) / s, (b.width + 2 * grow) / s + 2,
                        (b.height + 2 * grow) / s + 2) &
               cv::Rect(0, 0, small.width, small.height);
    }
    UpdateReference(cur, frozen);
    if (bg_updates % 16 == 0) bg_update.setTo(255);
    bg_update(frozen).setTo(0);
    cv::accumulateWeighted(bg_small, bg_model, opts.background_rate, bg_update);
  }

  // The full-resolution reference of the static scene for silhouettes
  // (MeasureSilhouette's `reference`): the newest frame's pixels where the
  // model finds no foreground (its foreground grown by one model pixel, so
  // the aircraft's faint rim stays out), outside the track's window, that
  // stood still (below). Where the aircraft is, the reference keeps the
  // scene from before it came. (A model pixel is marked clean when it may
  // be copied, even where a moving part kept some of its pixels out.)
  void UpdateReference(const Past& cur, const cv::Rect& frozen) {
    if (bg_ref.empty()) {
      bg_ref = cur.plane.clone();
      bg_ref_clean = cv::Mat::zeros(bg_update.size(), CV_8UC1);
      return;
    }
    // Every 4th frame: the scene changes slowly, and a 1080p copy costs.
    if (cur.index % 4 != 0) return;
    cv::erode(bg_update, bg_ref_small, cv::Mat::ones(3, 3, CV_8U));
    bg_ref_small(frozen).setTo(0);
    const int s = BackgroundScale();
    cv::resize(bg_ref_small, bg_ref_mask, cv::Size(bg_ref_small.cols * s, bg_ref_small.rows * s), 0,
               0, cv::INTER_NEAREST);
    const cv::Rect covered(0, 0, bg_ref_mask.cols, bg_ref_mask.rows);
    // Only what stood still over the last kStillFrames frames: a thin
    // moving part (a wing edge-on, too faint in the model to be its
    // foreground) would otherwise be copied in and leave its ghost along
    // the track.
    constexpr std::size_t kStillFrames = 4;
    if (ring.size() > kStillFrames) {
      const cv::Mat& before = ring[ring.size() - 1 - kStillFrames].plane;
      cv::absdiff(cur.plane(covered), before(covered), bg_ref_still);
      cv::compare(bg_ref_still, cv::Scalar(opts.background_diff_gray), bg_ref_still, cv::CMP_LT);
      bg_ref_mask &= bg_ref_still;
    }
    cur.plane(covered).copyTo(bg_ref(covered), bg_ref_mask);
    bg_ref_clean |= bg_ref_small;
  }
  // Whether the reference is clean over all but kSuspectFraction of the
  // model pixels within half the box's size around `box`.
  bool ReferenceClean(const io::PixelBox& box) const {
    if (bg_ref_clean.empty()) return false;
    const cv::Rect around = ModelRect(box, std::max(box.width, box.height) / 2);
    constexpr double kSuspectFraction = 0.01;
    return !around.empty() &&
           cv::countNonZero(bg_ref_clean(around)) >= (1.0 - kSuspectFraction) * around.area();
  }
  // `box` grown by `grow` on each side, in model pixels, clipped to the model.
  cv::Rect ModelRect(const io::PixelBox& box, int grow) const {
    const int s = BackgroundScale();
    return cv::Rect((box.x - grow) / s, (box.y - grow) / s, (box.width + 2 * grow) / s + 1,
                    (box.height + 2 * grow) / s + 1) &
           cv::Rect(0, 0, bg_model.cols, bg_model.rows);
  }

  // The silhouette around `box`. Where the reference is clean the
  // silhouette is measured against it first (textured ground, the
  // horizon). Where it may hold the aircraft itself (in view from the first
  // frame, or lined up long enough for the model to learn it), its ghost
  // would join the silhouette: the window's border is tried first then,
  // the reference only where that fails (a border on textured ground).
  // Where the reference is clean and a running track expects an area
  // (`expected_area_px` > 0), both are measured and the one nearer that
  // area is taken: on textured ground the border finds only a part of the
  // aircraft, while the reference shows whatever changed where it could not
  // be refreshed (a cloud drifting behind the track's window).
  std::optional<Silhouette> MeasureAround(const Past& cur, const io::PixelBox& box,
                                          double expected_area_px = 0.0) const {
    auto against = [&](const cv::Mat& reference) {
      return MeasureSilhouette(cur.plane, box, opts.silhouette_margin_px, opts.silhouette_sigma,
                               opts.silhouette_min_area_px, reference);
    };
    if (!BackgroundReady() || bg_ref.empty()) return against(cv::Mat());
    const bool clean = ReferenceClean(box);
    if (clean && expected_area_px > 0) {
      auto with = against(bg_ref);
      auto without = against(cv::Mat());
      if (!with || !without) return with ? with : without;
      const auto misfit = [&](const Silhouette& s) {
        return std::abs(std::log(s.area_px / expected_area_px));
      };
      return misfit(*with) <= misfit(*without) ? with : without;
    }
    if (clean) {
      if (auto sil = against(bg_ref)) return sil;
      return against(cv::Mat());
    }
    if (auto sil = against(cv::Mat())) return sil;
    return against(bg_ref);
  }

  // Acquisition candidates from the background model: foreground parts of
  // at least background_min_area_px in the start region, re-measured as
  // silhouettes in the frame (clean, wholly inside the image).
  const std::vector<Blob>& SilhouetteCandidates(const Past& cur) {
    sil_candidates.clear();
    if (!BackgroundReady() || bg_fg.empty()) return sil_candidates;
    const int s = BackgroundScale();
    const cv::Rect small_rect(0, 0, bg_fg.cols, bg_fg.rows);
    const cv::Rect region =
        cv::Rect(start_rect.x / s, start_rect.y / s, (start_rect.width + s - 1) / s,
                 (start_rect.height + s - 1) / s) &
        small_rect;
    if (region.empty()) return sil_candidates;
    const int n =
        cv::connectedComponentsWithStats(bg_fg(region), bg_labels, bg_stats, bg_cents, 8, CV_32S);
    constexpr int kMaxParts = 8;             // measured, largest first: the cost stays bounded
    std::vector<std::pair<int, int>> parts;  // (area, label)
    for (int l = 1; l < n; ++l) {
      const double area = static_cast<double>(bg_stats.at<int>(l, cv::CC_STAT_AREA)) * s * s;
      if (area < opts.background_min_area_px) continue;
      if (area > opts.max_area_px) {
        ++stats.rejected_candidates;
        continue;
      }
      parts.emplace_back(bg_stats.at<int>(l, cv::CC_STAT_AREA), l);
    }
    std::sort(parts.begin(), parts.end(), std::greater<>());
    if (parts.size() > kMaxParts) {
      stats.rejected_candidates += static_cast<std::int64_t>(parts.size() - kMaxParts);
      parts.resize(kMaxParts);
    }
    for (const auto& [area, l] : parts) {
      const io::PixelBox box{(region.x + bg_stats.at<int>(l, cv::CC_STAT_LEFT)) * s,
                             (region.y + bg_stats.at<int>(l, cv::CC_STAT_TOP)) * s,
                             bg_stats.at<int>(l, cv::CC_STAT_WIDTH) * s,
                             bg_stats.at<int>(l, cv::CC_STAT_HEIGHT) * s};
      // The box is a foreground part already: no growing by WithForeground.
      const auto sil = MeasureAround(cur, box);
      // The silhouette must hold the foreground part (to a model pixel):
      // a part of the silhouette measured in a window that cuts it is not.
      const cv::Rect part(box.x + s, box.y + s, std::max(1, box.width - 2 * s),
                          std::max(1, box.height - 2 * s));
      if (!sil || CutByEdge(sil->bbox) || sil->area_px < opts.background_min_area_px / 2 ||
          (part & cv::Rect(sil->bbox.x, sil->bbox.y, sil->bbox.width, sil->bbox.height)) != part) {
        ++stats.rejected_candidates;
        continue;
      }
      Blob b;
      b.px = sil->px;
      b.area_px = sil->area_px;
      b.bbox = sil->bbox;
      sil_candidates.push_back(b);
    }
    stats.background_candidates += static_cast<std::int64_t>(sil_candidates.size());
    return sil_candidates;
  }

  // The blob is the size of the track's recent blobs (area, and box within
  // the square root of the area ratio plus a pixel of noise each side).
  // Unknown right after k changed, as the difference blob grows or shrinks
  // with the separation of its two lobes.
  bool SizeConsistent(const Blob& b) const {
    if (area_smoothed_px <= 0) return true;
    const double r = opts.max_area_ratio;
    if (b.area_px > r * area_smoothed_px || b.area_px * r < area_smoothed_px) return false;
    const double rd = std::sqrt(r);
    const auto dim_ok = [rd](int now, int before) {
      return now <= rd * before + kBoxSlackPx && before <= rd * now + kBoxSlackPx;
    };
    return dim_ok(b.bbox.width, last_blob.bbox.width) &&
           dim_ok(b.bbox.height, last_blob.bbox.height);
  }

  // Changes k only once the track has a few detections beyond its
  // confirmation: a fresh track's velocity is still rough, and a wrong k
  // (too short) loses a slow blob.
  void AdaptGap(double period_s) {
    if (++track_detections < opts.confirm_window) return;
    const int before = k;
    k = AdaptFrameGap(k, kf.velocity_px_s().norm() * period_s, opts);
    if (k != before) area_smoothed_px = 0;  // the blob's size changes with k
  }

  void Drop() {
    tracking = false;
    ++stats.tracks_dropped;
    k = opts.frame_gap;
    misses = coast_run = small_run = 0;
    last_silhouette = {};
    last_silhouette_area_px = 0;
    tentatives.clear();
    sil_tentatives.clear();
    sil_noise.Reset();
    blob_noise.Reset();
    sil_long.Reset();
    blob_long.Reset();
  }

  bool LooksLikeAircraft(const PixelKalman& f, double period_s) const {
    const Eigen::Vector2d v = f.velocity_px_s() * period_s;  // px per frame
    const Eigen::Vector2d sv = f.velocity_sigma_px_s() * period_s;
    const double speed = v.norm();
    return speed <= opts.max_speed_px_per_frame && speed >= opts.min_speed_px_per_frame &&
           std::abs(v.y()) <= opts.max_vertical_ratio * std::abs(v.x()) + 2.0 * sv.y();
  }

  // The predicted difference blob (the last one, widened by the motion over
  // the current gap) plus margins for the prediction's uncertainty and for
  // coasting, clipped to the image.
  cv::Rect Window(const PixelKalman& pred, double span_s) const {
    const Eigen::Vector2d p = pred.position_px();
    const Eigen::Vector2d v = pred.velocity_px_s();
    const Eigen::Vector2d s = pred.position_sigma_px();
    const double extra = opts.window_margin_px + opts.window_coast_growth_px * coast_run;
    const double r2 = R() * R();
    double hw = 0.5 * last_blob.bbox.width + 0.5 * std::abs(v.x()) * span_s + extra +
                opts.window_sigma * std::sqrt(s.x() * s.x() + r2);
    double hh = 0.5 * last_blob.bbox.height + 0.5 * std::abs(v.y()) * span_s + extra +
                opts.window_sigma * std::sqrt(s.y() * s.y() + r2);
    // A filter told to expect huge accelerations predicts huge windows; the
    // image bounds them (and keeps the casts below in range).
    hw = std::min(hw, static_cast<double>(image.width));
    hh = std::min(hh, static_cast<double>(image.height));
    const int x0 = static_cast<int>(std::floor(p.x() - hw));
    const int y0 = static_cast<int>(std::floor(p.y() - hh));
    const int x1 = static_cast<int>(std::ceil(p.x() + hw));
    const int y1 = static_cast<int>(std::ceil(p.y() + hh));
    return cv::Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1) & cv::Rect(0, 0, image.width, image.height);
  }

  std::optional<io::Observation2d> Process(const video::Frame& f) {
    Check(f);
    have_last = true;
    last_index = f.index;
    last_utc = f.utc;
    ++stats.frames;
    ring.push_back({f.index, f.utc, f.plane, SparseMean(f.plane, opts.illumination_grid_step_px)});
    while (static_cast<int>(ring.size()) > opts.frame_gap_max + 1) ring.pop_front();
    UpdateBackground(ring.back());
    if (ring.size() < 2) return std::nullopt;

    const int gap = std::min(k, static_cast<int>(ring.size()) - 1);
    const Past& cur = ring.back();
    const Past& old = ring[ring.size() - 1 - static_cast<std::size_t>(gap)];
    const TimeNs t = MidpointTime(old.utc, cur.utc);
    const double jump_gray = cur.mean_gray - old.mean_gray;
    const bool jumped = std::abs(jump_gray) > opts.illumination_jump_gray;
    const double offset_gray = opts.illumination_compensation ? jump_gray : 0.0;
    if (tracking) return Track(cur, old, t, jumped, offset_gray);
    if (!acquiring) return std::nullopt;
    return Acquire(cur, old, t, jumped, offset_gray);
  }

  std::optional<io::Observation2d> Track(const Past& cur, const Past& old, TimeNs t, bool jumped,
                                         double offset_gray) {
    const double period_s = FramePeriodS();
    if (auto obs = FollowSilhouette(cur, period_s)) {
      // The silhouette is measured in one frame: the pair's illumination
      // change does not touch it (the pair is still counted as skipped).
      if (jumped) ++stats.illumination_skips;
      return obs;
    }
    const double span_s = ToSeconds(cur.utc - old.utc);
    const PixelKalman pred = kf.Predicted(t, Q());
    if (!image.Contains(pred.position_px())) {
      Drop();  // the aircraft left the image
      return std::nullopt;
    }
    const cv::Rect window = opts.search == SearchMode::kFullFrame
                                ? cv::Rect(0, 0, image.width, image.height)
                                : Window(pred, span_s);
    bool skip = jumped || window.empty();
    const BlobDetector::Result* res = nullptr;
    if (!skip) {
      // The lobes are at the blob's two ends: pair them up to its length
      // (the last blob's box) plus the motion over the gap.
      const double length_px = std::hypot(last_blob.bbox.width, last_blob.bbox.height) +
                               pred.velocity_px_s().norm() * span_s + opts.window_margin_px;
      res = &detector.Detect(cur.plane, old.plane, window, offset_gray, length_px);
      skip = res->changed_fraction > opts.max_changed_fraction;
    }
    if (skip) {
      // Not a miss: the frame pair says nothing about the aircraft. Coast,
      // but not forever (a flickering light would otherwise hold the track).
      ++stats.illumination_skips;
      kf = pred;
      if (++coast_run > opts.max_coast_frames + 2 * opts.frame_gap_max) {
        Drop();
        return std::nullopt;
      }
      ++stats.coasted;
      return Coast(cur, t, pred);
    }

    // A filter last updated by a silhouette is at the previous frame's
    // time, after this pair's midpoint: blob centroids are moved there.
    const Eigen::Vector2d lag_px = pred.velocity_px_s() * ToSeconds(pred.time() - t);
    int best = -1;
    double best_d2 = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < res->blobs.size(); ++i) {
      const Blob& b = res->blobs[i];
      if (b.area_px < opts.track_min_area_px || b.area_px > opts.max_area_px) continue;
      if (std::abs(b.balance) > opts.max_lobe_imbalance) continue;
      if (!SizeConsistent(b)) continue;
      const double d2 = pred.Mahalanobis2(b.px + lag_px, R(b));
      if (d2 <= opts.gate_chi2 && d2 < best_d2) {
        best_d2 = d2;
        best = static_cast<int>(i);
      }
    }
    stats.rejected_candidates += static_cast<std::int64_t>(res->blobs.size()) - (best >= 0 ? 1 : 0);
    kf = pred;
    if (best < 0) {
      if (auto obs = SilhouetteAtPrediction(cur, pred)) return obs;
      ++coast_run;
      if (++misses > opts.max_coast_frames + k) {
        Drop();
        return std::nullopt;
      }
      ++stats.coasted;
      return Coast(cur, t, pred);
    }

    const Blob blob = res->blobs[static_cast<std::size_t>(best)];
    kf.Update(blob.px + lag_px, R(blob));
    last_blob = blob;
    area_smoothed_px = area_smoothed_px <= 0
                           ? blob.area_px
                           : area_smoothed_px + kAreaSmoothing * (blob.area_px - area_smoothed_px);
    misses = coast_run = 0;
    ++stats.detections;
    const io::Observation2d obs = Detection(cur, t, blob, &pred);
    small_run = blob.area_px < opts.end_area_px ? small_run + 1 : 0;
    if (small_run >= opts.end_frames) {
      Drop();  // the aircraft faded below what the difference can follow
    } else {
      AdaptGap(period_s);
    }
    return obs;
  }

  void Confirm(const Tentative tent) {  // a copy: the hypotheses are cleared
    if (!bg_ref_clean.empty()) {
      const io::PixelBox& b = tent.last.bbox;
      bg_ref_clean(ModelRect(b, 0)).setTo(0);
    }
    tentatives.clear();
    sil_tentatives.clear();
    tracking = true;
    kf = tent.kf;
    last_blob = tent.last;
    area_smoothed_px = tent.last.area_px;
    misses = coast_run = track_detections = 0;
    small_run = tent.last.area_px < opts.end_area_px ? 1 : 0;
    ++stats.tracks_started;
    ++stats.detections;
  }

  // Associates the candidates measured at time t with the hypotheses, best
  // χ² first (a pairing must pass the gate and imply an aircraft-like
  // speed), and returns the index of one that is now confirmed (M of N hits
  // and aircraft-like motion), or −1; then hypotheses that can no longer
  // reach M hits go and unused candidates start new ones.
  int Associate(std::vector<Tentative>& tents, const std::vector<const Blob*>& candidates, TimeNs t,
                double period_s) {
    struct Pair {
      double d2;
      std::size_t tentative, candidate;
    };
    std::vector<Pair> pairs;
    std::vector<PixelKalman> preds;
    preds.reserve(tents.size());
    for (std::size_t ti = 0; ti < tents.size(); ++ti) {
      const Tentative& tent = tents[ti];
      preds.push_back(tent.kf.Predicted(t, Q()));
      const double frames = std::max(1e-9, ToSeconds(t - tent.last_t) / period_s);
      for (std::size_t ci = 0; ci < candidates.size(); ++ci) {
        const double d2 = preds[ti].Mahalanobis2(candidates[ci]->px, R());
        const double speed = (candidates[ci]->px - tent.last.px).norm() / frames;
        if (d2 <= opts.gate_chi2 && speed <= opts.max_speed_px_per_frame) {
          pairs.push_back({d2, ti, ci});
        }
      }
    }
    std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.d2 < b.d2; });
    std::vector<int> assigned(tents.size(), -1);
    std::vector<bool> used(candidates.size(), false);
    for (const Pair& p : pairs) {
      if (assigned[p.tentative] >= 0 || used[p.candidate]) continue;
      assigned[p.tentative] = static_cast<int>(p.candidate);
      used[p.candidate] = true;
    }

    int confirmed = -1;
    for (std::size_t ti = 0; ti < tents.size(); ++ti) {
      Tentative& tent = tents[ti];
      tent.kf = preds[ti];
      tent.history <<= 1;
      ++tent.age_frames;
      if (assigned[ti] < 0) continue;
      const Blob& b = *candidates[static_cast<std::size_t>(assigned[ti])];
      tent.kf.Update(b.px, R());
      tent.history |= 1u;
      tent.last = b;
      tent.last_t = t;
      if (Hits(tent.history, opts.confirm_window) >= opts.confirm_hits &&
          LooksLikeAircraft(tent.kf, period_s)) {
        if (confirmed < 0 || Hits(tent.history, opts.confirm_window) >
                                 Hits(tents[confirmed].history, opts.confirm_window)) {
          confirmed = static_cast<int>(ti);
        }
      }
    }
    if (confirmed >= 0) return confirmed;

    // A hypothesis that can no longer reach M hits within N frames goes.
    // It counts as a rejected candidate: its blobs did not move like an
    // aircraft.
    stats.rejected_candidates += std::erase_if(tents, [&](const Tentative& tent) {
      const int span = std::min(tent.age_frames, opts.confirm_window);
      const int misses_in_window = span - Hits(tent.history, opts.confirm_window);
      return misses_in_window > opts.confirm_window - opts.confirm_hits;
    });
    const double velocity_sigma_px_s = 0.5 * opts.max_speed_px_per_frame / period_s;
    for (std::size_t ci = 0; ci < candidates.size(); ++ci) {
      if (used[ci]) continue;
      if (static_cast<int>(tents.size()) >= opts.max_tentatives) {
        ++stats.rejected_candidates;
        continue;
      }
      Tentative tent;
      tent.kf = PixelKalman(t, candidates[ci]->px, R(), velocity_sigma_px_s);
      tent.last = *candidates[ci];
      tent.last_t = t;
      tents.push_back(tent);
    }
    return -1;
  }

  std::optional<io::Observation2d> Acquire(const Past& cur, const Past& old, TimeNs t, bool jumped,
                                           double offset_gray) {
    const double period_s = FramePeriodS();
    // The silhouette path: foreground against the background model (which
    // removes the frame-wide offset itself), at the newer frame's time.
    if (BackgroundReady()) {
      std::vector<const Blob*> sil;
      for (const Blob& b : SilhouetteCandidates(cur)) {
        if (!Excluded(b.px)) sil.push_back(&b);
      }
      const int confirmed = Associate(sil_tentatives, sil, cur.utc, period_s);
      if (confirmed >= 0) {
        const Tentative tent = sil_tentatives[static_cast<std::size_t>(confirmed)];
        Confirm(tent);
        area_smoothed_px = 0;  // a difference blob is not the silhouette's size
        small_run = 0;
        Silhouette s;
        s.px = tent.last.px;
        s.area_px = tent.last.area_px;
        s.bbox = tent.last.bbox;
        const io::Observation2d obs = SilhouetteObservation(cur, s);
        AdaptGap(period_s);
        return obs;
      }
    }

    // An illumination change would appear as blobs everywhere: the frame
    // pair is skipped and the tentative tracks neither gain nor lose.
    if (jumped) {
      ++stats.illumination_skips;
      return std::nullopt;
    }
    const cv::Rect region = opts.search == SearchMode::kFullFrame
                                ? cv::Rect(0, 0, image.width, image.height)
                                : start_rect;
    const BlobDetector::Result& res =
        detector.Detect(cur.plane, old.plane, region, offset_gray, opts.lobe_pair_max_px);
    if (res.changed_fraction > opts.max_changed_fraction) {
      ++stats.illumination_skips;
      return std::nullopt;
    }

    // A blob cut by the image edge is not a measurement (its centroid is
    // biased inward): it neither starts nor confirms a hypothesis.
    std::vector<const Blob*> candidates;
    for (const Blob& b : res.blobs) {
      if (b.area_px >= opts.acquire_min_area_px && b.area_px <= opts.max_area_px &&
          !CutByEdge(b.bbox) && !Excluded(b.px)) {
        candidates.push_back(&b);
      } else {
        ++stats.rejected_candidates;
      }
    }
    const int confirmed = Associate(tentatives, candidates, t, period_s);
    if (confirmed >= 0) {
      Confirm(tentatives[static_cast<std::size_t>(confirmed)]);
      const io::Observation2d obs = Detection(cur, t, last_blob);
      AdaptGap(period_s);
      return obs;
    }
    return std::nullopt;
  }
};

Tracker::Tracker(camera::ImageSize image, const TrackerOptions& opts) {
  if (const std::string problem = opts.Validate(); !problem.empty()) {
    throw ConfigError("tracker options: " + problem);
  }
  if (image.width < 1 || image.height < 1) {
    throw ConfigError(
        fmt::format("tracker: image size {}x{} must be positive", image.width, image.height));
  }
  impl_ = std::make_unique<Impl>(image, opts);
  impl_->start_rect = StartRect(image, opts);
  if (impl_->start_rect.empty()) {
    throw ConfigError(fmt::format(
        "tracker options: the start region (start_region, start_side_width_px, start_row_*_px or "
        "start_rect_*_px) lies outside the {}x{} image",
        image.width, image.height));
  }
}

Tracker::~Tracker() = default;
Tracker::Tracker(Tracker&&) noexcept = default;
Tracker& Tracker::operator=(Tracker&&) noexcept = default;

std::optional<io::Observation2d> Tracker::Process(const video::Frame& frame) {
  return impl_->Process(frame);
}
const TrackerStats& Tracker::stats() const { return impl_->stats; }
bool Tracker::tracking() const { return impl_->tracking; }
std::optional<io::PixelBox> Tracker::track_box() const { return impl_->TrackBox(); }
std::optional<Eigen::Vector2d> Tracker::track_velocity_px_s() const {
  if (!impl_->tracking) return std::nullopt;
  return impl_->kf.velocity_px_s();
}
void Tracker::SetExclusions(std::vector<io::PixelBox> boxes) {
  impl_->exclusions = std::move(boxes);
}
void Tracker::SetAcquiring(bool on) {
  if (!on) {
    impl_->tentatives.clear();
    impl_->sil_tentatives.clear();
  }
  impl_->acquiring = on;
}
void Tracker::DropTrack() {
  if (impl_->tracking) impl_->Drop();
}
int Tracker::frame_gap() const { return impl_->k; }
const TrackerOptions& Tracker::options() const { return impl_->opts; }

}  // namespace deptrack::track
