// Tests of the simulated camera video: the silhouette against its truth, the
// background, the hard cases and the video files.
#include "deptrack/sim/render.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "deptrack/core/error.hpp"
#include "deptrack/plan/plan.hpp"
#include "deptrack/sim/aircraft.hpp"
#include "deptrack/site/site.hpp"
#include "support/support.hpp"

namespace deptrack {
namespace {

using testing::RepoPath;
using testing::TempDir;

class RenderTest : public ::testing::Test {
 protected:
  RenderTest()
      : site_(site::LoadSite(RepoPath("config/kokc_17r.toml"))),
        camera_(plan::MakeNominalCamera(site_, "master")),
        size_(plan::NominalImageSize(site_, "master")) {}

  // A noise-free scene so that images can be compared pixel by pixel.
  static sim::RenderOptions Clean() {
    sim::RenderOptions o;
    o.noise_sigma_gray = 0.0;
    return o;
  }
  // The aircraft `range_m` from the camera along the ray of `px`, flying
  // down the runway and climbing at 4°.
  sim::SceneState SceneAt(double range_m, Eigen::Vector2d px = {320, 300},
                          const std::string& type = "737") const {
    const auto ray = camera_.BackProject(px);
    sim::SceneState s;
    s.aircraft = sim::AircraftByName(type);
    const Eigen::Vector3d along = site_.Runway().along_unit_enu();
    s.pose = sim::AircraftPose{ray.origin_enu_m + range_m * ray.direction_enu,
                               80.0 * (along + Eigen::Vector3d(0, 0, 0.07)), along};
    return s;
  }
  cv::Mat Render(const sim::SceneState& s, const sim::RenderOptions& o,
                 sim::FrameTruth* truth = nullptr) const {
    std::mt19937_64 rng(3);
    auto f = sim::RenderFrame(camera_, size_, s, o, rng);
    if (truth) *truth = f.truth;
    return f.image;
  }
  cv::Mat Background(const sim::RenderOptions& o, double t_s = 0.0) const {
    sim::SceneState s;
    s.video_time_s = t_s;
    return Render(s, o);
  }

  site::Site site_;
  camera::Pinhole camera_;
  camera::ImageSize size_;
};

// Per-pixel silhouette coverage measured from the image alone: how far each
// green value moved from the background toward the aircraft's colour.
cv::Mat MeasuredAlpha(const cv::Mat& img, const cv::Mat& bg, const sim::RenderOptions& o) {
  cv::Mat alpha(img.size(), CV_64FC1);
  for (int v = 0; v < img.rows; ++v)
    for (int u = 0; u < img.cols; ++u) {
      const double b = bg.at<cv::Vec3b>(v, u)[1], x = img.at<cv::Vec3b>(v, u)[1];
      alpha.at<double>(v, u) = (b - x) / (b - o.aircraft_bgr[1]);
    }
  return alpha;
}

struct Blob {
  double area = 0;
  Eigen::Vector2d centroid{0, 0};
};
// Threshold at half contrast (the binary blob a detector would see) or the
// coverage-weighted moments.
Blob Measure(const cv::Mat& alpha, bool weighted) {
  Blob b;
  for (int v = 0; v < alpha.rows; ++v)
    for (int u = 0; u < alpha.cols; ++u) {
      const double a = alpha.at<double>(v, u);
      const double w = weighted ? std::clamp(a, 0.0, 1.0) : (a > 0.5 ? 1.0 : 0.0);
      b.area += w;
      b.centroid += w * Eigen::Vector2d(u, v);
    }
  if (b.area > 0) b.centroid /= b.area;
  return b;
}

TEST_F(RenderTest, SilhouetteCentroidAndAreaMatchTheTruth) {
  const auto o = Clean();
  const cv::Mat bg = Background(o);
  struct Case {
    double range_m;
    const char* type;
  };
  for (const auto& c : {Case{900, "737"}, Case{2500, "737"}, Case{6000, "737"},
                        Case{1500, "seneca"}, Case{4000, "747"}}) {
    SCOPED_TRACE(fmt::format("{} at {} m", c.type, c.range_m));
    sim::FrameTruth truth;
    const cv::Mat img = Render(SceneAt(c.range_m, {300, 280}, c.type), o, &truth);
    ASSERT_TRUE(truth.visible);
    EXPECT_NEAR(truth.range_m, c.range_m, 1e-6);
    const cv::Mat alpha = MeasuredAlpha(img, bg, o);
    const Blob thresholded = Measure(alpha, false), weighted = Measure(alpha, true);
    // Binarising biases the centroid of thin parts (wings a pixel or two
    // tall) a little; the coverage-weighted centroid has no such bias.
    EXPECT_LT((thresholded.centroid - truth.centroid_px).norm(), c.range_m <= 2500 ? 0.2 : 0.5);
    EXPECT_LT((weighted.centroid - truth.centroid_px).norm(), 0.05);
    EXPECT_NEAR(thresholded.area / truth.area_px, 1.0, 0.10);
    EXPECT_NEAR(weighted.area / truth.area_px, 1.0, 0.02);
    // The silhouette is around the trajectory point, within a fuselage
    // length of it.
    ASSERT_TRUE(truth.reference_px);
    const double length_px = camera_.params().focal_px * 70.0 / c.range_m;
    EXPECT_LT((truth.centroid_px - *truth.reference_px).norm(), length_px);
  }
}

TEST_F(RenderTest, SizeFollowsRange) {
  const auto o = Clean();
  sim::FrameTruth near, far;
  Render(SceneAt(1500), o, &near);
  Render(SceneAt(3000), o, &far);
  ASSERT_TRUE(near.visible && far.visible);
  // Twice as far: a quarter of the area.
  EXPECT_NEAR(near.area_px / far.area_px, 4.0, 0.3);
  // Seen from behind, the 737's span sets the width: f·span/range.
  const cv::Mat alpha = MeasuredAlpha(Render(SceneAt(1500), o), Background(o), o);
  int u_min = 10000, u_max = -1;
  for (int v = 0; v < alpha.rows; ++v)
    for (int u = 0; u < alpha.cols; ++u)
      if (alpha.at<double>(v, u) > 0.5) u_min = std::min(u_min, u), u_max = std::max(u_max, u);
  const double span_px = camera_.params().focal_px * 35.8 / 1500;
  EXPECT_NEAR(u_max - u_min + 1, span_px, 0.08 * span_px);
}

TEST_F(RenderTest, EdgesAreAntiAliased) {
  const auto o = Clean();
  const cv::Mat alpha = MeasuredAlpha(Render(SceneAt(2000), o), Background(o), o);
  int full = 0, partial = 0;
  for (int v = 0; v < alpha.rows; ++v)
    for (int u = 0; u < alpha.cols; ++u) {
      const double a = alpha.at<double>(v, u);
      if (a > 0.95) ++full;
      if (a > 0.1 && a < 0.9) ++partial;
    }
  EXPECT_GT(full, 50);
  EXPECT_GT(partial, 20);  // intermediate gray levels along the outline
}

TEST_F(RenderTest, NotVisibleBehindTheCameraOrBeyondTheImage) {
  const auto o = Clean();
  const cv::Mat bg = Background(o);
  auto behind = SceneAt(1000);
  behind.pose->p_enu_m = camera_.Center() - 1000.0 * site_.Runway().along_unit_enu();
  sim::FrameTruth t1, t2;
  const cv::Mat img = Render(behind, o, &t1);
  EXPECT_FALSE(t1.visible);
  EXPECT_EQ(cv::norm(img, bg, cv::NORM_INF), 0.0);
  Render(SceneAt(3000, {-400, 240}), o, &t2);  // far left of the image
  EXPECT_FALSE(t2.visible);
  EXPECT_EQ(t2.area_px, 0.0);
}

TEST_F(RenderTest, SkyAboveTheHorizonGrassBelow) {
  auto o = Clean();
  o.horizon_elevation_deg = 1.0;  // a tree line one degree up: ground in the lower image
  const sim::SceneRenderer r(camera_, size_, o);
  const double row = r.HorizonRow(320);
  ASSERT_GT(row, 50);
  ASSERT_LT(row, size_.height - 50);
  const cv::Mat& bg = r.background();
  const auto sky = bg.at<cv::Vec3b>(static_cast<int>(row) - 20, 320);
  const auto grass = bg.at<cv::Vec3b>(static_cast<int>(row) + 20, 320);
  EXPECT_GT(sky[0] + sky[1] + sky[2], grass[0] + grass[1] + grass[2] + 200);
  // The sky gets bluer (more blue than red) and darker with elevation.
  const auto top = bg.at<cv::Vec3b>(0, 320);
  EXPECT_GE(sky[2], top[2]);
  EXPECT_GT(top[0], top[2]);
  // With the geometric horizon the KOKC camera sees only sky (its view
  // starts ~0.15° above the horizontal).
  EXPECT_GT(sim::SceneRenderer(camera_, size_, Clean()).HorizonRow(320), size_.height);
}

TEST_F(RenderTest, NoiseHasTheRequestedSigma) {
  auto o = Clean();
  o.noise_sigma_gray = 3.0;
  const cv::Mat a = Background(o), b = Background(Clean());
  cv::Mat d;
  cv::subtract(a, b, d, cv::noArray(), CV_64FC3);
  cv::Scalar mean, sd;
  cv::meanStdDev(d.reshape(1), mean, sd);
  EXPECT_NEAR(sd[0], 3.0, 0.15);
  EXPECT_NEAR(mean[0], 0.0, 0.1);
}

TEST_F(RenderTest, BirdsAreSmallFastBlobs) {
  auto o = Clean();
  o.bird_count = 6;
  const cv::Mat bg = Background(Clean());
  auto blobs = [&](double t_s) {
    cv::Mat diff, mask, labels, stats, centroids;
    cv::absdiff(Background(o, t_s), bg, diff);
    cv::extractChannel(diff, diff, 1);
    cv::threshold(diff, mask, 20, 255, cv::THRESH_BINARY);
    const int n = cv::connectedComponentsWithStats(mask, labels, stats, centroids);
    std::vector<Eigen::Vector2d> out;
    for (int i = 1; i < n; ++i) {
      EXPECT_LE(stats.at<int>(i, cv::CC_STAT_WIDTH), 6);
      EXPECT_LE(stats.at<int>(i, cv::CC_STAT_HEIGHT), 5);
      out.emplace_back(centroids.at<double>(i, 0), centroids.at<double>(i, 1));
    }
    return out;
  };
  // Over a few seconds every bird crosses; at any instant some are in view.
  size_t seen = 0;
  for (double t = 0; t < 8; t += 0.5) seen = std::max(seen, blobs(t).size());
  EXPECT_GE(seen, 2u);
  EXPECT_LE(seen, 6u);
  // Fast: between frames 1/15 s apart the blobs move by several pixels.
  for (double t = 0; t < 8; t += 0.5) {
    const auto a = blobs(t), b = blobs(t + 1.0 / 15);
    if (a.empty() || a.size() != b.size()) continue;
    double nearest = 1e9;
    for (const auto& q : b) nearest = std::min(nearest, (q - a[0]).norm());
    EXPECT_GT(nearest, 2.0);
    EXPECT_LT(nearest, 25.0);
    return;
  }
  ADD_FAILURE() << "no pair of frames with the same birds in view";
}

TEST_F(RenderTest, IlluminationStepChangesTheMean) {
  auto o = Clean();
  o.illumination_step = true;
  o.illumination_step_time_s = 5.0;
  o.illumination_gain = 0.8;
  const double before = cv::mean(Background(o, 4.9))[1];
  const double after = cv::mean(Background(o, 5.1))[1];
  EXPECT_NEAR(after / before, 0.8, 0.01);
  EXPECT_NEAR(before, cv::mean(Background(Clean()))[1], 1e-9);
}

TEST_F(RenderTest, CloudsDriftSlowly) {
  auto o = Clean();
  o.clouds = true;
  o.cloud_drift_px_s = 3.0;
  const cv::Mat plain = Background(Clean());
  const cv::Mat c0 = Background(o, 0.0), c1 = Background(o, 1.0 / 15), c10 = Background(o, 10);
  EXPECT_GT(cv::norm(c0, plain, cv::NORM_INF), 5.0);  // the blobs are there
  // Between frames the field moves 0.2 px: soft blobs change by little.
  EXPECT_LT(cv::norm(c0, c1, cv::NORM_INF), 3.0);
  EXPECT_GT(cv::norm(c0, c10, cv::NORM_L1), cv::norm(c0, c1, cv::NORM_L1) * 5);
}

TEST_F(RenderTest, ShakeMovesTheImageAndTheTruth) {
  auto o = Clean();
  o.shake_sigma_px = 1.5;
  const sim::RenderOptions plain = Clean();
  sim::FrameTruth still, shaken;
  Render(SceneAt(1500), plain, &still);
  const cv::Mat img = Render(SceneAt(1500), o, &shaken);
  ASSERT_TRUE(shaken.visible);
  EXPECT_GT(shaken.shake_px.norm(), 0.0);
  EXPECT_LT((shaken.centroid_px - still.centroid_px - shaken.shake_px).norm(), 1e-9);
  // And the image agrees with the moved truth (the sky gradient is smooth,
  // so the unshaken background is a fine reference).
  const Blob b = Measure(MeasuredAlpha(img, Background(plain), plain), true);
  EXPECT_LT((b.centroid - shaken.centroid_px).norm(), 0.1);
}

TEST_F(RenderTest, OccluderHidesPartOfTheSilhouette) {
  auto o = Clean();
  sim::FrameTruth free;
  Render(SceneAt(1500), o, &free);
  // A pole over pixel columns u0 − 3 .. u0 + 4, edges on pixel boundaries.
  const int u0 = static_cast<int>(std::round(free.centroid_px.x()));
  const double u = u0;
  o.occluder_px = {{u - 3.5, -1}, {u + 4.5, -1}, {u + 4.5, 500}, {u - 3.5, 500}};
  sim::FrameTruth hidden;
  const cv::Mat img = Render(SceneAt(1500), o, &hidden);
  ASSERT_TRUE(hidden.visible);
  EXPECT_NEAR(hidden.unoccluded_area_px, free.area_px, 1e-6);
  EXPECT_LT(hidden.area_px, free.area_px - 1.0);
  EXPECT_EQ(img.at<cv::Vec3b>(100, static_cast<int>(std::round(u))), o.occluder_bgr);
  // The weighted blob of what is left (outside the pole) matches the truth.
  cv::Mat alpha = MeasuredAlpha(img, Background(o), o);
  for (int v = 0; v < alpha.rows; ++v)
    for (int x = u0 - 3; x <= u0 + 4; ++x) alpha.at<double>(v, x) = 0;
  EXPECT_LT((Measure(alpha, true).centroid - hidden.centroid_px).norm(), 0.05);
  EXPECT_NEAR(Measure(alpha, true).area, hidden.area_px, 0.02 * hidden.area_px);
}

TEST_F(RenderTest, SecondAircraftIsDrawnButNotInTheTruth) {
  auto o = Clean();
  const auto s = SceneAt(2000, {450, 200});
  o.second_track = {{0, s.pose->p_enu_m, s.pose->v_enu_mps},
                    {kNsPerSecond, s.pose->p_enu_m + s.pose->v_enu_mps, s.pose->v_enu_mps}};
  sim::SceneState none;
  none.t = kNsPerSecond / 2;
  sim::FrameTruth truth;
  const cv::Mat img = Render(none, o, &truth);
  EXPECT_FALSE(truth.visible);
  ASSERT_TRUE(truth.second_visible);
  const Eigen::Vector2d mid_px = *camera_.Project(s.pose->p_enu_m + 0.5 * s.pose->v_enu_mps);
  EXPECT_LT((truth.second_centroid_px - mid_px).norm(), 10.0);
  EXPECT_GT(cv::norm(img, Background(Clean()), cv::NORM_INF), 50.0);
  none.t = 2 * kNsPerSecond;  // after its track ends: gone
  EXPECT_EQ(cv::norm(Render(none, o), Background(Clean()), cv::NORM_INF), 0.0);
}

// Shading: the silhouette's colour runs from aircraft_top_bgr at its top to
// aircraft_bgr at its bottom; the truth (geometric) does not change.
TEST_F(RenderTest, ShadedAircraftRunsFromTopToBottomColour) {
  auto flat = Clean();
  auto shaded = Clean();
  shaded.aircraft_top_bgr = cv::Vec3b(240, 240, 240);  // brighter than the sky
  sim::FrameTruth t_flat, t_shaded;
  const auto scene = SceneAt(700);
  const cv::Mat a = Render(scene, flat, &t_flat), b = Render(scene, shaded, &t_shaded);
  ASSERT_TRUE(t_flat.visible);
  EXPECT_EQ(t_flat.centroid_px, t_shaded.centroid_px);
  EXPECT_EQ(t_flat.area_px, t_shaded.area_px);
  // Rows of the silhouette: the shaded one is brighter at the top than at
  // the bottom, the flat one is not.
  cv::Mat diff;
  cv::absdiff(a, Background(flat), diff);
  cv::Mat mask;
  cv::extractChannel(diff, mask, 1);
  const cv::Rect box = cv::boundingRect(mask > 20);
  ASSERT_GT(box.height, 4);
  auto row_mean = [&](const cv::Mat& img, int r) {
    cv::Mat g;
    cv::extractChannel(img(cv::Rect(box.x, r, box.width, 1)), g, 1);
    return cv::mean(g, mask(cv::Rect(box.x, r, box.width, 1)) > 20)[0];
  };
  const int top = box.y + 1, bottom = box.y + box.height - 2;
  EXPECT_GT(row_mean(b, top), row_mean(b, bottom) + 40);
  EXPECT_NEAR(row_mean(a, top), row_mean(a, bottom), 40);
}

// The sensor's temporal behaviour: a fixed pattern is the same in every
// frame, readout banding is constant along a row and new every frame, and
// gain flicker scales the whole frame.
TEST_F(RenderTest, FixedPatternRowNoiseAndFlickerBehaveAsTheirNamesSay) {
  auto pattern = Clean();
  pattern.fixed_pattern_sigma_gray = 4.0;
  {
    const sim::SceneRenderer r(camera_, size_, pattern);
    std::mt19937_64 rng(5);
    sim::SceneState s;
    const cv::Mat f1 = r.Render(s, rng).image, f2 = r.Render(s, rng).image;
    EXPECT_EQ(cv::norm(f1, f2, cv::NORM_INF), 0.0);
    cv::Mat d;
    cv::subtract(f1, Background(Clean()), d, cv::noArray(), CV_64FC3);
    cv::Scalar mean, sd;
    cv::meanStdDev(d.reshape(1), mean, sd);
    EXPECT_NEAR(sd[0], 4.0, 0.3);
  }
  auto rows = Clean();
  rows.row_noise_sigma_gray = 3.0;
  {
    const sim::SceneRenderer r(camera_, size_, rows);
    std::mt19937_64 rng(5);
    sim::SceneState s;
    const cv::Mat f1 = r.Render(s, rng).image, f2 = r.Render(s, rng).image;
    cv::Mat d;
    cv::subtract(f1, f2, d, cv::noArray(), CV_64FC3);
    cv::Mat g;
    cv::extractChannel(d, g, 1);
    // Along a row (sky, away from the horizon) the difference is one offset;
    // between rows it varies with σ √2.
    double within = 0, n = 0;
    std::vector<double> offsets;
    for (int v = 0; v < 100; ++v) {
      cv::Scalar m, sd;
      cv::meanStdDev(g.row(v), m, sd);
      within += sd[0];
      ++n;
      offsets.push_back(m[0]);
    }
    EXPECT_LT(within / n, 0.6);  // rounding only
    double ss = 0;
    for (double o : offsets) ss += o * o;
    EXPECT_NEAR(std::sqrt(ss / offsets.size()), 3.0 * std::sqrt(2.0), 1.2);
  }
  auto flicker = Clean();
  flicker.gain_flicker_sigma = 0.05;
  {
    const sim::SceneRenderer r(camera_, size_, flicker);
    std::mt19937_64 rng(5);
    sim::SceneState s;
    std::vector<double> means;
    for (int i = 0; i < 20; ++i) means.push_back(cv::mean(r.Render(s, rng).image)[1]);
    const auto [lo, hi] = std::minmax_element(means.begin(), means.end());
    EXPECT_GT(*hi - *lo, 5.0);  // ~ 4 σ of 5 % of a ~200 grey sky
  }
}

TEST_F(RenderTest, RejectsBadOptions) {
  auto o = Clean();
  o.subsamples = 0;
  EXPECT_THROW(sim::SceneRenderer(camera_, size_, o), ConfigError);
  EXPECT_THROW(sim::SceneRenderer(camera_, {0, 480}, Clean()), ConfigError);
}

// A short departure-like track: straight, climbing, in view of the master.
std::vector<sim::StateEnu> ShortTrack(const camera::Pinhole& cam, const site::Site& site) {
  const auto ray = cam.BackProject({320, 350});
  const Eigen::Vector3d v = 80.0 * site.Runway().along_unit_enu() + Eigen::Vector3d(0, 0, 5);
  const TimeNs t0 = FromSeconds(1374838153.0);
  return {{t0, ray.origin_enu_m + 1500 * ray.direction_enu, v},
          {t0 + 10 * kNsPerSecond, ray.origin_enu_m + 1500 * ray.direction_enu + 10 * v, v}};
}

void CheckVideo(const std::string& codec, const camera::Pinhole& cam, camera::ImageSize size,
                const site::Site& site, double tolerance_px) {
  TempDir dir;
  const auto path = (dir.path() / (codec == "mjpg" ? "clip.avi" : "clip.mp4")).string();
  sim::VideoOptions vo;
  vo.codec = codec;
  vo.frame_rate_hz = 15;
  vo.duration_s = 1.0;
  vo.clock_offset_s = 0.25;
  const auto track = ShortTrack(cam, site);
  const auto video = sim::RenderVideo(cam, size, track, sim::AircraftByName("737"), vo, path);
  ASSERT_EQ(video.frames.size(), 15u);
  for (size_t k = 0; k < video.frames.size(); ++k) {
    EXPECT_EQ(video.frames[k].frame, static_cast<std::int64_t>(k));
    // Camera clock behind GPS: stamp = true time − offset.
    EXPECT_EQ(video.frames[k].utc, track.front().t + FromSeconds(k / 15.0) - FromSeconds(0.25));
    EXPECT_TRUE(video.frames[k].truth->visible);
  }
  cv::VideoCapture cap(path);
  ASSERT_TRUE(cap.isOpened()) << path;
  int n = 0;
  cv::Mat frame;
  double max_err_px = 0;
  while (cap.read(frame)) {
    ASSERT_EQ(frame.cols, size.width);
    ASSERT_EQ(frame.rows, size.height);
    // The decoded frame still shows the aircraft where the truth says.
    const auto& t = video.truth[static_cast<size_t>(n)];
    cv::Mat g;
    cv::extractChannel(frame, g, 1);
    // Only the aircraft is dark: its coverage-weighted centroid.
    cv::Mat alpha;
    g.convertTo(alpha, CV_64F, -1.0 / (222.0 - 76.0), 222.0 / (222.0 - 76.0));
    cv::threshold(alpha, alpha, 0.15, 0, cv::THRESH_TOZERO);
    const cv::Moments m = cv::moments(alpha, false);
    ASSERT_GT(m.m00, 20);
    const Eigen::Vector2d c(m.m10 / m.m00, m.m01 / m.m00);
    max_err_px = std::max(max_err_px, (c - t.centroid_px).norm());
    ++n;
  }
  EXPECT_EQ(n, 15);
  EXPECT_LT(max_err_px, tolerance_px);  // after JPEG/H.264 compression
  const auto back = video::ReadFrameStamps(video::StampsPathFor(path));
  EXPECT_TRUE(back.rejected.empty());
  ASSERT_EQ(back.value.size(), video.frames.size());
  for (size_t k = 0; k < back.value.size(); ++k) {
    EXPECT_EQ(back.value[k].frame, video.frames[k].frame);
    EXPECT_EQ(back.value[k].utc, video.frames[k].utc);
    ASSERT_TRUE(back.value[k].truth);
    EXPECT_NEAR(back.value[k].truth->u_px, video.frames[k].truth->u_px, 1e-4);
    EXPECT_NEAR(back.value[k].truth->area_px, video.frames[k].truth->area_px, 0.01);
  }
}

TEST_F(RenderTest, MjpegVideoReadsBackWithItsSidecar) {
  CheckVideo("mjpg", camera_, size_, site_, 0.3);
}

TEST_F(RenderTest, H264VideoReadsBackWithItsSidecar) {
  if (const auto why = sim::CodecUnavailableReason("h264"); !why.empty())
    GTEST_SKIP() << "h264: " << why;
  CheckVideo("h264", camera_, size_, site_, 0.6);
}

TEST_F(RenderTest, VideoErrorsNameThePathAndTheCause) {
  TempDir dir;
  sim::VideoOptions vo;
  vo.duration_s = 0.2;
  const auto track = ShortTrack(camera_, site_);
  const auto type = sim::AircraftByName("737");
  EXPECT_THROW(sim::RenderVideo(camera_, size_, track, type, vo, (dir.path() / "x.mp4").string()),
               ConfigError);
  const auto bad = (dir.path() / "no" / "such" / "dir" / "x.avi").string();
  try {
    sim::RenderVideo(camera_, size_, track, type, vo, bad);
    ADD_FAILURE() << "no error for an unwritable path";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
    // The video is written beside its final name first: the error says why
    // that place cannot be written.
    EXPECT_NE(std::string(e.what()).find("No such file or directory"), std::string::npos)
        << e.what();
  }
  vo.codec = "vp9";
  EXPECT_THROW(sim::RenderVideo(camera_, size_, track, type, vo, bad), ConfigError);
}

TEST(Aircraft, KnownTypesAndTheirSize) {
  const auto seneca = sim::AircraftByName("seneca");
  EXPECT_NEAR(seneca.span_m, 11.9, 0.1);
  EXPECT_NEAR(seneca.length_m, 8.7, 0.1);
  EXPECT_NEAR(sim::AircraftByName("737").span_m, 35.8, 0.1);
  EXPECT_NEAR(sim::AircraftByName("747").length_m, 70.7, 0.1);
  EXPECT_EQ(sim::AircraftByName("SENECA").name, "seneca");
  try {
    sim::AircraftByName("a380");
    ADD_FAILURE();
  } catch (const ConfigError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("a380"), std::string::npos);
    EXPECT_NE(msg.find("seneca, 737, 747"), std::string::npos) << msg;
  }
}

TEST(Aircraft, BodyModelSpansTheTypeDimensions) {
  for (const auto& name : sim::KnownAircraftNames()) {
    const auto type = sim::AircraftByName(name);
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e9), hi = -lo;
    for (const auto& part : sim::BodyModel(type))
      for (const auto& v : part.vertices_body_m) lo = lo.cwiseMin(v), hi = hi.cwiseMax(v);
    EXPECT_NEAR(hi.x() - lo.x(), type.length_m, 0.05 * type.length_m) << name;
    EXPECT_NEAR(hi.y() - lo.y(), type.span_m, 0.02 * type.span_m) << name;
    EXPECT_NEAR(hi.z(), type.tail_height_m, 0.05 * type.tail_height_m) << name;
  }
}

TEST(Aircraft, BodyFrameFollowsTheVelocityWithWingsLevel) {
  const Eigen::Vector3d v(10, -70, 6);
  const Eigen::Matrix3d r = sim::EnuFromBody(v);
  EXPECT_LT((r.col(0) - v.normalized()).norm(), 1e-12);
  EXPECT_NEAR(r.col(1).z(), 0.0, 1e-12);  // wings level
  EXPECT_GT(r.col(2).z(), 0.9);           // upright
  EXPECT_NEAR(r.determinant(), 1.0, 1e-12);
  // Standing still: the hint's direction.
  const Eigen::Matrix3d still = sim::EnuFromBody(Eigen::Vector3d::Zero(), {0, -1, 0});
  EXPECT_LT((still.col(0) - Eigen::Vector3d(0, -1, 0)).norm(), 1e-12);
}

}  // namespace
}  // namespace deptrack
