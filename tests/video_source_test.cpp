// The video file source (libavcodec straight to the tracker's plane) against
// an independent decode of the same files: OpenCV's FFmpeg backend to BGR,
// then the plane taken from the BGR image, as deptrack did before. The
// planes must agree to the rounding of the colour conversion, for MJPEG
// (full-range JPEG) and H.264 (video range), and every frame's plane must
// stay as it was while later frames are decoded (the tracker keeps them).
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <vector>

#include "deptrack/core/error.hpp"
#include "deptrack/sim/render.hpp"
#include "deptrack/video/mjpeg_writer.hpp"
#include "deptrack/video/source.hpp"
#include "deptrack/video/stamps.hpp"
#include "support/support.hpp"

namespace deptrack::video {
namespace {

namespace fs = std::filesystem;
constexpr int kFrames = 12;
constexpr int kWidth = 160, kHeight = 120;

// Colourful frames: hue bands that move, a dark blob, noise; the colour
// planes differ from each other and from the luma everywhere.
cv::Mat TestFrame(int i) {
  cv::Mat bgr(kHeight, kWidth, CV_8UC3);
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x)
      bgr.at<cv::Vec3b>(y, x) = {static_cast<uchar>((x * 3 + i * 7) % 256),
                                 static_cast<uchar>(40 + (y * 2 + x) % 180),
                                 static_cast<uchar>(255 - (y * 5 + i * 11) % 256)};
  cv::circle(bgr, {30 + 8 * i, 60}, 12, {20, 30, 25}, cv::FILLED);
  cv::Mat noise(bgr.size(), CV_8UC3);
  cv::randn(noise, cv::Scalar::all(0), cv::Scalar::all(3));
  cv::add(bgr, noise, bgr);
  return bgr;
}

void WriteSidecar(const std::string& video, int n) {
  std::vector<FrameStamp> stamps;
  for (int i = 0; i < n; ++i) stamps.push_back({i, FromSeconds(1.0e9 + i / 15.0), std::nullopt});
  WriteFrameStamps(StampsPathFor(video), stamps, TimeBase::kUnixEpoch);
}

std::string WriteMjpeg(const testing::TempDir& dir) {
  const std::string path = (dir.path() / "clip.avi").string();
  MjpegAviWriter w(path, {kWidth, kHeight}, 15.0, 90);
  for (int i = 0; i < kFrames; ++i) w.Write(TestFrame(i));
  w.Close();
  WriteSidecar(path, kFrames);
  return path;
}

// H.264 in MP4 through the renderer's writer (FFmpeg's libx264 via OpenCV);
// empty when this build cannot write it.
std::string WriteH264(const testing::TempDir& dir) {
  if (!sim::CodecUnavailableReason("h264").empty()) return "";
  const std::string path = (dir.path() / "clip.mp4").string();
  cv::VideoWriter w(path, cv::CAP_FFMPEG, cv::VideoWriter::fourcc('a', 'v', 'c', '1'), 15.0,
                    {kWidth, kHeight});
  if (!w.isOpened()) return "";
  for (int i = 0; i < kFrames; ++i) w.write(TestFrame(i));
  w.release();
  WriteSidecar(path, kFrames);
  return path;
}

std::vector<cv::Mat> DecodeWithOpenCv(const std::string& path, Plane plane) {
  cv::VideoCapture cap(path, cv::CAP_FFMPEG);
  std::vector<cv::Mat> out;
  cv::Mat bgr;
  while (cap.read(bgr)) out.push_back(ExtractPlane(bgr, plane).clone());
  return out;
}

std::vector<cv::Mat> DecodeWithSource(const std::string& path, Plane plane, int threads = 0) {
  VideoFileOptions o;
  o.plane = plane;
  o.decoder_threads = threads;
  auto src = OpenVideoFile(path, o);
  std::vector<cv::Mat> out;
  while (auto f = src->Next()) {
    EXPECT_EQ(f->plane.type(), CV_8UC1);
    EXPECT_EQ(f->index, static_cast<std::int64_t>(out.size()));
    out.push_back(f->plane);  // no copy: the source must not reuse it
  }
  return out;
}

// Agreement to the rounding of the colour conversion: libswscale's BGR
// path (8-bit tables; for video-range H.264 interpolated chroma) and ours
// (nearest chroma, 16-bit fixed point) differ by a grey level or so, more
// only at the sharp colour edges of these synthetic frames (chroma
// subsampling) and, for grey, where BGR clipped a saturated colour. A wrong
// plane, range or matrix is tens of levels off everywhere.
void ExpectPlanesAgree(const std::string& path, Plane plane, double max_mean,
                       double max_outlier_fraction) {
  const auto ours = DecodeWithSource(path, plane);
  const auto ref = DecodeWithOpenCv(path, plane);
  ASSERT_EQ(ours.size(), static_cast<size_t>(kFrames));
  ASSERT_EQ(ref.size(), static_cast<size_t>(kFrames));
  for (size_t i = 0; i < ours.size(); ++i) {
    ASSERT_EQ(ours[i].size(), ref[i].size());
    cv::Mat diff;
    cv::absdiff(ours[i], ref[i], diff);
    const double outliers = cv::countNonZero(diff > 4) / static_cast<double>(diff.total());
    EXPECT_LE(cv::mean(diff)[0], max_mean) << ToString(plane) << " frame " << i;
    EXPECT_LE(outliers, max_outlier_fraction) << ToString(plane) << " frame " << i;
  }
  // The test can tell planes apart: another plane of the reference is far.
  const auto other = DecodeWithOpenCv(path, plane == Plane::kRed ? Plane::kBlue : Plane::kRed);
  cv::Mat diff;
  cv::absdiff(ours[0], other[0], diff);
  EXPECT_GT(cv::mean(diff)[0], 20.0) << ToString(plane);
}

TEST(VideoSource, MjpegPlanesMatchADecodeToBgr) {
  testing::TempDir dir;
  const std::string path = WriteMjpeg(dir);
  for (const Plane p : {Plane::kGreen, Plane::kBlue, Plane::kRed})
    ExpectPlanesAgree(path, p, 1.2, 0.02);
  // The luma itself against BGR → grey of the converted image.
  ExpectPlanesAgree(path, Plane::kGray, 1.2, 0.05);
}

TEST(VideoSource, VideoRangeH264PlanesMatchADecodeToBgr) {
  testing::TempDir dir;
  const std::string path = WriteH264(dir);
  if (path.empty()) GTEST_SKIP() << "no H.264 encoder in this build";
  for (const Plane p : {Plane::kGreen, Plane::kBlue, Plane::kRed})
    ExpectPlanesAgree(path, p, 2.0, 0.08);
  ExpectPlanesAgree(path, Plane::kGray, 2.0, 0.08);
}

// A side camera's source keeps the whole picture as well: the BGR image is
// what an independent decode gives (to libswscale's rounding), and its green
// channel agrees with the plane delivered alongside it.
TEST(VideoSource, KeepColorDeliversTheBgrPictureWithItsPlane) {
  testing::TempDir dir;
  const std::string path = WriteMjpeg(dir);
  VideoFileOptions o;
  o.keep_color = true;
  auto src = OpenVideoFile(path, o);
  cv::VideoCapture cap(path, cv::CAP_FFMPEG);
  int n = 0;
  while (auto f = src->Next()) {
    cv::Mat ref;
    ASSERT_TRUE(cap.read(ref));
    ASSERT_EQ(f->color.type(), CV_8UC3);
    ASSERT_EQ(f->color.size(), ref.size());
    cv::Mat diff;
    cv::absdiff(f->color, ref, diff);
    EXPECT_LE(cv::mean(diff)[0], 2.0) << "frame " << n;
    cv::Mat green;
    cv::extractChannel(f->color, green, 1);
    cv::absdiff(green, f->plane, diff);
    EXPECT_LE(cv::mean(diff)[0], 2.0) << "frame " << n;
    ++n;
  }
  EXPECT_EQ(n, kFrames);
  // Without it, no colour (the trackers' sources do not pay for it).
  auto plain = OpenVideoFile(path, {});
  EXPECT_TRUE(plain->Next()->color.empty());
}

TEST(VideoSource, EveryFrameKeepsItsOwnPixelsWhateverTheThreads) {
  testing::TempDir dir;
  const std::string path = WriteMjpeg(dir);
  const auto kept = DecodeWithSource(path, Plane::kGreen, 1);  // all held at once
  const auto threaded = DecodeWithSource(path, Plane::kGreen, 2);
  ASSERT_EQ(kept.size(), static_cast<size_t>(kFrames));
  ASSERT_EQ(threaded.size(), kept.size());
  for (size_t i = 0; i < kept.size(); ++i) {
    // Frames differ from each other (the blob moves)...
    if (i > 0) {
      EXPECT_GT(cv::norm(kept[i], kept[i - 1], cv::NORM_L1), 1000.0) << i;
    }
    // ... and each is what a decode of that frame alone gives.
    EXPECT_EQ(cv::norm(kept[i], threaded[i], cv::NORM_INF), 0.0) << i;
  }
  EXPECT_EQ(DecoderThreads(3), 3);
  EXPECT_GE(DecoderThreads(0), 1);
}

TEST(VideoSource, ATruncatedFileEndsWithAnErrorNamingItAfterTheGoodFrames) {
  testing::TempDir dir;
  const std::string complete = WriteMjpeg(dir);
  const std::string path = (dir.path() / "cut.avi").string();
  fs::copy_file(complete, path);
  fs::copy_file(complete + ".stamps.csv", path + ".stamps.csv");
  fs::resize_file(path, fs::file_size(path) * 6 / 10);
  auto src = OpenVideoFile(path);
  EXPECT_EQ(src->expected_frames(), kFrames);
  std::vector<cv::Mat> got;
  try {
    while (auto f = src->Next()) got.push_back(f->plane);
    ADD_FAILURE() << "no error at the end of a truncated file";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find("truncated or corrupt"), std::string::npos) << msg;
  }
  EXPECT_GT(got.size(), 3u);
  EXPECT_LT(got.size(), static_cast<size_t>(kFrames));
  // What was returned is intact: the same as the complete file's frames.
  const auto full = DecodeWithSource(complete, Plane::kGreen);
  for (size_t i = 0; i + 1 < got.size(); ++i)
    EXPECT_EQ(cv::norm(got[i], full[i], cv::NORM_INF), 0.0) << i;
}

TEST(VideoSource, GarbageAndCorruptFramesAreInputErrorsNamingTheFile) {
  testing::TempDir dir;
  const std::string garbage = dir.Write("garbage.avi", std::string(50000, 'x'));
  WriteSidecar(garbage, kFrames);
  try {
    OpenVideoFile(garbage);
    ADD_FAILURE() << "garbage opened";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(garbage + ": cannot be decoded"), std::string::npos)
        << e.what();
  }
  // A clip whose later frames are overwritten with junk: the good frames
  // come out, then an InputError naming the file (never a crash).
  const std::string path = WriteMjpeg(dir);
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    const auto size = static_cast<std::streamoff>(fs::file_size(path));
    f.seekp(size / 2);
    const std::string junk(static_cast<size_t>(size / 4), '\x5a');
    f.write(junk.data(), static_cast<std::streamsize>(junk.size()));
  }
  auto src = OpenVideoFile(path);
  int n = 0;
  try {
    while (src->Next()) ++n;
    ADD_FAILURE() << "no error for a corrupt file";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  EXPECT_GT(n, 2);
  EXPECT_LT(n, kFrames);
}

}  // namespace
}  // namespace deptrack::video
