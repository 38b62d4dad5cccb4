// USB/CSI cameras through V4L2, without hardware: the capture logic
// (src/video/v4l2_link.hpp) over a fake device that speaks the ioctl
// protocol in memory (QUERYCAP, S_FMT, REQBUFS, QUERYBUF, mmap of its own
// buffers, a QBUF/DQBUF queue, STREAMON/OFF), filled with real JPEGs
// (cv::imencode) or YUYV made from a known BGR picture; then the same link
// inside LiveSource, whose fault handling (stall, loss, reconnect) it must
// get; then the real libv4l2 layer on /dev/video0 when there is one.
#include <gtest/gtest.h>
#include <linux/videodev2.h>
#include <sys/mman.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <ctime>
#include <deque>
#include <filesystem>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "deptrack/core/error.hpp"
#include "deptrack/video/live_source.hpp"
#include "support/live_reader.hpp"
#include "video/v4l2_link.hpp"

namespace deptrack::video {
namespace {

using detail::V4l2Device;
using detail::V4l2Format;
using detail::V4l2Link;
using detail::V4l2LinkOptions;
using Steady = std::chrono::steady_clock;
using testing::Since;
using testing::SourceReader;
using testing::WaitFor;

constexpr int kW = 160;
constexpr int kH = 120;
const std::string kPath = "/dev/fake0";

TimeNs ClockNs(clockid_t clock) {
  timespec t{};
  clock_gettime(clock, &t);
  return static_cast<TimeNs>(t.tv_sec) * kNsPerSecond + t.tv_nsec;
}

// Smooth colours (JPEG keeps them well; neighbouring pixels share chroma
// closely, as YUYV needs); `phase` makes each picture of a run different.
cv::Mat KnownPicture(int phase = 0) {
  cv::Mat bgr(kH, kW, CV_8UC3);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x)
      bgr.at<cv::Vec3b>(y, x) =
          cv::Vec3b(static_cast<uchar>(60 + (phase % 100)), static_cast<uchar>(20 + y * 200 / kH),
                    static_cast<uchar>(30 + x * 200 / kW));
  return bgr;
}

// BT.601, limited range (what COLOR_YUV2BGR_YUYV undoes); each pair of
// pixels shares the mean of their chroma.
std::vector<std::uint8_t> Yuyv(const cv::Mat& bgr) {
  std::vector<std::uint8_t> out;
  out.reserve(static_cast<std::size_t>(bgr.total()) * 2);
  auto clamp = [](double v) { return static_cast<std::uint8_t>(std::clamp(v + 0.5, 0.0, 255.0)); };
  for (int y = 0; y < bgr.rows; ++y)
    for (int x = 0; x < bgr.cols; x += 2) {
      double luma[2], cb = 0, cr = 0;
      for (int i = 0; i < 2; ++i) {
        const auto p = bgr.at<cv::Vec3b>(y, x + i);
        const double b = p[0], g = p[1], r = p[2];
        luma[i] = 16 + (65.481 * r + 128.553 * g + 24.966 * b) / 255;
        cb += (128 + (-37.797 * r - 74.203 * g + 112.0 * b) / 255) / 2;
        cr += (128 + (112.0 * r - 93.786 * g - 18.214 * b) / 255) / 2;
      }
      out.insert(out.end(), {clamp(luma[0]), clamp(cb), clamp(luma[1]), clamp(cr)});
    }
  return out;
}

std::vector<std::uint8_t> Jpeg(const cv::Mat& bgr) {
  std::vector<std::uint8_t> out;
  cv::imencode(".jpg", bgr, out, {cv::IMWRITE_JPEG_QUALITY, 95});
  return out;
}

// The camera behind the fake device: what it can do, and its state, which
// the test reads and drives while a link owns the device.
struct FakeCamera {
  // What it is.
  std::uint32_t caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
  std::vector<std::uint32_t> formats = {V4L2_PIX_FMT_MJPEG, V4L2_PIX_FMT_YUYV};
  std::optional<cv::Size> only_size;  // answers S_FMT with this size whatever is asked
  std::uint32_t clock_flag = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
  bool fail_streamon = false;
  bool feed = false;  // a new picture every few ms while streaming

  struct Picture {
    std::vector<std::uint8_t> data;
    std::uint32_t flags = 0;
    timeval stamp{};
  };

  std::mutex mutex;
  std::condition_variable changed;
  // State.
  bool open = false;
  int opens = 0;
  int closes = 0;
  int streamoffs = 0;
  bool streaming = false;
  bool gone = false;
  std::uint32_t format = 0;
  int width = 0;
  int height = 0;
  std::vector<std::vector<std::uint8_t>> buffers;
  std::vector<bool> mapped;
  std::deque<std::uint32_t> queued;
  std::deque<Picture> pending;
  TimeNs last_stamp_ns = 0;  // the monotonic stamp of the last picture pushed, ns (µs steps)
  int fed = 0;
  std::int64_t dequeued = 0;

  // A picture made from `bgr` in the negotiated format, captured now.
  void Push(const cv::Mat& bgr, std::uint32_t flags = 0) {
    const std::lock_guard lock(mutex);
    PushLocked(format == V4L2_PIX_FMT_YUYV ? Yuyv(bgr) : Jpeg(bgr), flags);
  }
  void PushData(std::vector<std::uint8_t> data, std::uint32_t flags = 0) {
    const std::lock_guard lock(mutex);
    PushLocked(std::move(data), flags);
  }
  void PushLocked(std::vector<std::uint8_t> data, std::uint32_t flags) {
    const TimeNs mono = ClockNs(CLOCK_MONOTONIC);
    Picture p{std::move(data), flags, {}};
    p.stamp.tv_sec = static_cast<time_t>(mono / kNsPerSecond);
    p.stamp.tv_usec = static_cast<suseconds_t>((mono % kNsPerSecond) / 1000);
    last_stamp_ns = mono / 1000 * 1000;
    pending.push_back(std::move(p));
    changed.notify_all();
  }
  void Vanish() {
    const std::lock_guard lock(mutex);
    gone = true;
    changed.notify_all();
  }
  bool Streaming() {
    const std::lock_guard lock(mutex);
    return streaming;
  }
  int Mapped() {
    const std::lock_guard lock(mutex);
    return static_cast<int>(std::count(mapped.begin(), mapped.end(), true));
  }
};

class FakeDevice final : public V4l2Device {
 public:
  static constexpr int kFd = 42;
  static constexpr std::int64_t kOffsetStep = 1 << 16;

  explicit FakeDevice(std::shared_ptr<FakeCamera> camera) : c_(std::move(camera)) {}

  int Open(const std::string& path) override {
    const std::lock_guard lock(c_->mutex);
    if (path != kPath || c_->gone) return Error(ENOENT);
    c_->open = true;
    ++c_->opens;
    c_->streaming = false;
    c_->queued.clear();
    c_->pending.clear();
    return kFd;
  }
  int Close(int fd) override {
    const std::lock_guard lock(c_->mutex);
    if (fd != kFd || !c_->open) return Error(EBADF);
    c_->open = false;
    ++c_->closes;
    return 0;
  }
  int Ioctl(int fd, unsigned long request, void* arg) override {
    const std::lock_guard lock(c_->mutex);
    if (fd != kFd || !c_->open) return Error(EBADF);
    if (c_->gone) return Error(ENODEV);
    switch (request) {
      case VIDIOC_QUERYCAP: {
        auto* cap = static_cast<v4l2_capability*>(arg);
        *cap = {};
        std::strcpy(reinterpret_cast<char*>(cap->driver), "fake");
        std::strcpy(reinterpret_cast<char*>(cap->card), "Fake Camera");
        cap->capabilities = c_->caps | V4L2_CAP_DEVICE_CAPS;
        cap->device_caps = c_->caps;
        return 0;
      }
      case VIDIOC_S_FMT: {
        auto& pix = static_cast<v4l2_format*>(arg)->fmt.pix;
        const auto& f = c_->formats;
        if (std::find(f.begin(), f.end(), pix.pixelformat) == f.end()) pix.pixelformat = f.front();
        if (c_->only_size) {
          pix.width = static_cast<std::uint32_t>(c_->only_size->width);
          pix.height = static_cast<std::uint32_t>(c_->only_size->height);
        }
        const bool yuyv = pix.pixelformat == V4L2_PIX_FMT_YUYV;
        pix.bytesperline = yuyv ? pix.width * 2 : 0;
        pix.sizeimage = pix.width * pix.height * (yuyv ? 2 : 3);
        pix.field = V4L2_FIELD_NONE;
        c_->format = pix.pixelformat;
        c_->width = static_cast<int>(pix.width);
        c_->height = static_cast<int>(pix.height);
        return 0;
      }
      case VIDIOC_REQBUFS: {
        auto* r = static_cast<v4l2_requestbuffers*>(arg);
        if (r->memory != V4L2_MEMORY_MMAP) return Error(EINVAL);
        const std::size_t size = static_cast<std::size_t>(c_->width) * c_->height * 3;
        c_->buffers.assign(r->count, std::vector<std::uint8_t>(size));
        c_->mapped.assign(r->count, false);
        return 0;
      }
      case VIDIOC_QUERYBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (b->index >= c_->buffers.size()) return Error(EINVAL);
        b->length = static_cast<std::uint32_t>(c_->buffers[b->index].size());
        b->m.offset = static_cast<std::uint32_t>(b->index * kOffsetStep);
        return 0;
      }
      case VIDIOC_QBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        auto& q = c_->queued;
        if (b->index >= c_->buffers.size() || std::find(q.begin(), q.end(), b->index) != q.end())
          return Error(EINVAL);
        q.push_back(b->index);
        c_->changed.notify_all();
        return 0;
      }
      case VIDIOC_DQBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (!c_->streaming) return Error(EINVAL);
        if (c_->queued.empty() || c_->pending.empty()) return Error(EAGAIN);
        const std::uint32_t index = c_->queued.front();
        c_->queued.pop_front();
        auto picture = std::move(c_->pending.front());
        c_->pending.pop_front();
        auto& memory = c_->buffers[index];
        const std::size_t n = std::min(memory.size(), picture.data.size());
        if (n > 0) std::memcpy(memory.data(), picture.data.data(), n);
        b->index = index;
        b->bytesused = static_cast<std::uint32_t>(n);
        b->flags = picture.flags | c_->clock_flag;
        b->timestamp = picture.stamp;
        b->sequence = static_cast<std::uint32_t>(c_->dequeued++);
        return 0;
      }
      case VIDIOC_STREAMON:
        if (c_->fail_streamon) return Error(EIO);
        c_->streaming = true;
        return 0;
      case VIDIOC_STREAMOFF:
        c_->streaming = false;
        c_->queued.clear();
        ++c_->streamoffs;
        return 0;
      default:
        return Error(ENOTTY);
    }
  }
  void* Mmap(int fd, std::size_t length, std::int64_t offset) override {
    const std::lock_guard lock(c_->mutex);
    const auto index = static_cast<std::size_t>(offset / kOffsetStep);
    if (fd != kFd || index >= c_->buffers.size() || length > c_->buffers[index].size()) {
      errno = EINVAL;
      return MAP_FAILED;
    }
    c_->mapped[index] = true;
    return c_->buffers[index].data();
  }
  int Munmap(void* address, std::size_t) override {
    const std::lock_guard lock(c_->mutex);
    for (std::size_t i = 0; i < c_->buffers.size(); ++i)
      if (c_->buffers[i].data() == address && c_->mapped[i]) {
        c_->mapped[i] = false;
        return 0;
      }
    return Error(EINVAL);
  }
  int WaitForBuffer(int fd, int timeout_ms) override {
    std::unique_lock lock(c_->mutex);
    if (fd != kFd) return Error(EBADF);
    const auto until = Steady::now() + std::chrono::milliseconds(timeout_ms);
    if (c_->feed && c_->streaming && !c_->gone) {
      // A camera at 200 frames/s: every picture's stamp is another.
      c_->changed.wait_until(lock, std::min(until, Steady::now() + std::chrono::milliseconds(5)));
      c_->PushLocked(Yuyv(KnownPicture(c_->fed++)), 0);
    }
    const bool ready = c_->changed.wait_until(
        lock, until, [&] { return c_->gone || (!c_->pending.empty() && !c_->queued.empty()); });
    return ready ? 1 : 0;
  }

 private:
  static int Error(int e) {
    errno = e;
    return -1;
  }
  std::shared_ptr<FakeCamera> c_;
};

V4l2LinkOptions LinkOptions(Plane plane = Plane::kGreen, V4l2Format format = V4l2Format::kAuto) {
  V4l2LinkOptions o;
  o.width = kW;
  o.height = kH;
  o.plane = plane;
  o.format = format;
  return o;
}

std::unique_ptr<V4l2Link> OpenLink(const std::shared_ptr<FakeCamera>& camera,
                                   const V4l2LinkOptions& o = LinkOptions()) {
  return std::make_unique<V4l2Link>(kPath, o, std::make_unique<FakeDevice>(camera));
}

// The largest and the mean absolute difference.
std::pair<double, double> Difference(const cv::Mat& a, const cv::Mat& b) {
  EXPECT_EQ(a.size(), b.size());
  EXPECT_EQ(a.type(), b.type());
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  double max = 0;
  cv::minMaxLoc(diff.reshape(1), nullptr, &max);
  return {max, cv::mean(diff.reshape(1))[0]};
}

std::string ThrownMessage(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "(nothing thrown)";
}

TEST(V4l2Link, YuyvPlanesAndColourAgreeWithThePicture) {
  auto camera = std::make_shared<FakeCamera>();
  camera->formats = {V4L2_PIX_FMT_YUYV};  // auto falls back to it
  const cv::Mat known = KnownPicture();
  const auto yuyv = Yuyv(known);
  cv::Mat luma;
  cv::extractChannel(cv::Mat(kH, kW, CV_8UC2, const_cast<std::uint8_t*>(yuyv.data())), luma, 0);
  for (const Plane plane : {Plane::kGray, Plane::kBlue, Plane::kGreen, Plane::kRed}) {
    SCOPED_TRACE(std::string(ToString(plane)));
    auto link = OpenLink(camera, LinkOptions(plane));
    EXPECT_EQ(link->pixel_format(), V4L2_PIX_FMT_YUYV);
    camera->Push(known);
    ASSERT_TRUE(link->Read(0));
    EXPECT_EQ(link->width(), kW);
    EXPECT_EQ(link->height(), kH);
    cv::Mat p, color;
    link->TakePlane(p, 0, &color);
    ASSERT_EQ(p.type(), CV_8UC1);
    ASSERT_EQ(color.type(), CV_8UC3);
    const auto [color_max, color_mean] = Difference(color, known);
    EXPECT_LE(color_max, 4);  // fixed-point conversion and shared chroma
    EXPECT_LT(color_mean, 1.5);
    if (plane == Plane::kGray) {
      EXPECT_EQ(Difference(p, luma).first, 0);  // the Y samples themselves
    } else {
      const auto [max, mean] = Difference(p, ExtractPlane(known, plane));
      EXPECT_LE(max, 4);
      EXPECT_LT(mean, 1.5);
    }
  }
}

TEST(V4l2Link, MjpegPlanesAndColourAgreeWithThePicture) {
  auto camera = std::make_shared<FakeCamera>();
  const cv::Mat known = KnownPicture();
  for (const bool want_color : {true, false})
    for (const Plane plane : {Plane::kGray, Plane::kGreen, Plane::kRed}) {
      SCOPED_TRACE(std::string(ToString(plane)) + (want_color ? " with colour" : ""));
      auto o = LinkOptions(plane);
      o.keep_color = want_color;
      auto link = OpenLink(camera, o);
      EXPECT_EQ(link->pixel_format(), V4L2_PIX_FMT_MJPEG);  // auto prefers it
      camera->Push(known);
      ASSERT_TRUE(link->Read(0));
      cv::Mat p, color;
      link->TakePlane(p, 0, want_color ? &color : nullptr);
      ASSERT_EQ(p.type(), CV_8UC1);
      const auto [max, mean] = Difference(p, ExtractPlane(known, plane));
      EXPECT_LE(max, 10);  // JPEG at quality 95
      EXPECT_LT(mean, 2.0);
      if (want_color) {
        const auto [color_max, color_mean] = Difference(color, known);
        EXPECT_LE(color_max, 12);
        EXPECT_LT(color_mean, 2.0);
      }
    }
}

TEST(V4l2Link, EachPlaneIsABufferOfItsOwnAndBuffersAreRequeued) {
  auto camera = std::make_shared<FakeCamera>();
  for (const auto format : {V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_MJPEG}) {
    camera->formats = {format};
    auto link = OpenLink(camera);
    std::vector<cv::Mat> kept;
    // Far more pictures than the 4 buffers: each goes back to the driver.
    for (int i = 0; i < 100; ++i) {
      camera->Push(KnownPicture(i));
      ASSERT_TRUE(link->Read(i)) << i;
      cv::Mat p, color;
      link->TakePlane(p, i, &color);
      kept.push_back(p);
      kept.push_back(color);
    }
    for (std::size_t i = 2; i < kept.size(); ++i) EXPECT_NE(kept[i].data, kept[i - 2].data);
    // The blue channel of picture i is 60 + i; the planes kept are still theirs.
    const cv::Mat first_color = kept[1];
    const cv::Mat last_color = kept[kept.size() - 1];
    EXPECT_NEAR(cv::mean(first_color)[0], 60, 3);
    EXPECT_NEAR(cv::mean(last_color)[0], 60 + 99, 3);
    EXPECT_EQ(link->skipped(), 0);
    const std::lock_guard lock(camera->mutex);
    EXPECT_EQ(camera->dequeued % 100, 0);
    EXPECT_EQ(camera->queued.size(), camera->buffers.size());  // all back with the driver
    EXPECT_EQ(camera->buffers.size(), static_cast<std::size_t>(V4l2Link::kBuffers));
  }
}

TEST(V4l2Link, MonotonicBufferStampsAreBroughtToUtc) {
  auto camera = std::make_shared<FakeCamera>();
  auto link = OpenLink(camera);
  for (int i = 0; i < 5; ++i) {
    camera->Push(KnownPicture(i));
    // Dequeued later than captured: the stamp is the capture's, not now.
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    ASSERT_TRUE(link->Read(i));
    ASSERT_TRUE(link->StreamUtc());
    // The capture's monotonic stamp (to the µs the buffer holds) on the
    // realtime clock; the offset is read robustly, however loaded the
    // machine (a plain pair of reads can be preempted in between).
    TimeNs captured_mono = 0;
    {
      const std::lock_guard lock(camera->mutex);
      captured_mono = camera->last_stamp_ns;
    }
    const TimeNs captured_utc = captured_mono + detail::RealtimeMinusMonotonicNs();
    EXPECT_LT(std::abs(ToSeconds(*link->StreamUtc() - captured_utc)), 0.001);
    // ... and not the time of the read, 30 ms later.
    EXPECT_GT(std::abs(ToSeconds(NowUtc() - *link->StreamUtc())), 0.025);
  }
  // A driver that copies stamps from elsewhere (or does not say) gives none.
  camera->clock_flag = V4L2_BUF_FLAG_TIMESTAMP_COPY;
  camera->Push(KnownPicture());
  ASSERT_TRUE(link->Read(5));
  EXPECT_FALSE(link->StreamUtc());
}

TEST(V4l2Link, ADeviceThatCannotCaptureIsAnErrorNamingTheDevice) {
  auto camera = std::make_shared<FakeCamera>();
  camera->caps = V4L2_CAP_VIDEO_OUTPUT | V4L2_CAP_STREAMING;
  auto message = ThrownMessage([&] { OpenLink(camera); });
  EXPECT_NE(message.find(kPath), std::string::npos) << message;
  EXPECT_NE(message.find("not a video capture device"), std::string::npos) << message;

  camera->caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_READWRITE;
  message = ThrownMessage([&] { OpenLink(camera); });
  EXPECT_NE(message.find(kPath), std::string::npos) << message;
  EXPECT_NE(message.find("streaming"), std::string::npos) << message;

  message = ThrownMessage(
      [&] { V4l2Link(kPath + "x", LinkOptions(), std::make_unique<FakeDevice>(camera)); });
  EXPECT_NE(message.find(kPath + "x: cannot open: No such file or directory"), std::string::npos)
      << message;
  EXPECT_FALSE(camera->open);
}

TEST(V4l2Link, ADriverAnsweringAnotherSizeOrFormatIsAnErrorNamingBoth) {
  auto camera = std::make_shared<FakeCamera>();
  camera->only_size = cv::Size(640, 480);
  auto message = ThrownMessage([&] { OpenLink(camera); });
  EXPECT_NE(message.find(kPath), std::string::npos) << message;
  EXPECT_NE(message.find("asked for MJPG 160x120, the driver answers MJPG 640x480"),
            std::string::npos)
      << message;
  EXPECT_NE(message.find("asked for YUYV 160x120, the driver answers YUYV 640x480"),
            std::string::npos)
      << message;

  camera->only_size.reset();
  camera->formats = {V4L2_PIX_FMT_RGB24};
  message = ThrownMessage([&] { OpenLink(camera); });
  EXPECT_NE(message.find("asked for MJPG 160x120, the driver answers RGB3 160x120"),
            std::string::npos)
      << message;

  camera->formats = {V4L2_PIX_FMT_YUYV};
  message =
      ThrownMessage([&] { OpenLink(camera, LinkOptions(Plane::kGreen, V4l2Format::kMjpeg)); });
  EXPECT_NE(message.find("asked for MJPG 160x120, the driver answers YUYV 160x120"),
            std::string::npos)
      << message;
  EXPECT_EQ(message.find("asked for YUYV"), std::string::npos) << message;  // not tried
  EXPECT_FALSE(camera->open);
}

TEST(V4l2Link, NoBufferBeforeTheDeadlineEndsTheRead) {
  auto camera = std::make_shared<FakeCamera>();
  auto o = LinkOptions();
  const auto deadline = Steady::now() + std::chrono::milliseconds(300);
  o.interrupt = [&] { return Steady::now() > deadline; };
  auto link = OpenLink(camera, o);
  const auto t0 = Steady::now();
  const auto message = ThrownMessage([&] { link->Read(0); });
  EXPECT_NE(message.find(kPath + ": no picture"), std::string::npos) << message;
  EXPECT_GE(Since(t0), 0.25);
  EXPECT_LT(Since(t0), 2.0);
}

TEST(V4l2Link, ADeviceThatVanishesEndsTheLink) {
  auto camera = std::make_shared<FakeCamera>();
  auto link = OpenLink(camera);
  camera->Push(KnownPicture());
  ASSERT_TRUE(link->Read(0));
  camera->Vanish();
  const auto message = ThrownMessage([&] { link->Read(1); });
  EXPECT_NE(message.find(kPath + ": the device is gone (No such device)"), std::string::npos)
      << message;
  link.reset();
  EXPECT_FALSE(camera->open);
  EXPECT_EQ(camera->Mapped(), 0);
}

TEST(V4l2Link, ErrorFlaggedBuffersAndBrokenJpegsAreSkippedAndCounted) {
  auto camera = std::make_shared<FakeCamera>();
  auto link = OpenLink(camera);
  camera->Push(KnownPicture(1), V4L2_BUF_FLAG_ERROR);
  camera->PushData({0x12, 0x34, 0x56, 0x78, 0x9a});  // not a JPEG
  camera->PushData({});                              // nothing in it
  camera->Push(KnownPicture(7));
  ASSERT_TRUE(link->Read(0));
  EXPECT_EQ(link->skipped(), 3);
  cv::Mat p, color;
  link->TakePlane(p, 0, &color);
  EXPECT_NEAR(cv::mean(color)[0], 67, 3);  // the good one

  camera->formats = {V4L2_PIX_FMT_YUYV};
  link.reset();  // the fake serves one opener at a time
  link = OpenLink(camera);
  camera->PushData(std::vector<std::uint8_t>(kW * kH, 128));  // half a picture
  camera->Push(KnownPicture(9));
  ASSERT_TRUE(link->Read(0));
  EXPECT_EQ(link->skipped(), 1);
}

TEST(V4l2Link, DestructionStopsStreamingUnmapsAndCloses) {
  auto camera = std::make_shared<FakeCamera>();
  {
    auto link = OpenLink(camera);
    EXPECT_TRUE(camera->open);
    EXPECT_TRUE(camera->streaming);
    EXPECT_EQ(camera->Mapped(), V4l2Link::kBuffers);
  }
  EXPECT_FALSE(camera->open);
  EXPECT_FALSE(camera->streaming);
  EXPECT_EQ(camera->streamoffs, 1);
  EXPECT_EQ(camera->Mapped(), 0);
  EXPECT_EQ(camera->closes, 1);
  // Failing after the buffers are mapped undoes as much.
  camera->fail_streamon = true;
  const auto message = ThrownMessage([&] { OpenLink(camera); });
  EXPECT_NE(message.find(kPath + ": VIDIOC_STREAMON failed: Input/output error"), std::string::npos)
      << message;
  EXPECT_FALSE(camera->open);
  EXPECT_EQ(camera->Mapped(), 0);
  EXPECT_EQ(camera->closes, 2);
}

// LiveSource over the fake device.

LiveSourceOptions SourceOptions(const std::string& url = "v4l2://" + kPath) {
  LiveSourceOptions o;
  o.name = "usb";
  o.url = url;
  o.size = {kW, kH};
  o.open_timeout_s = 1.0;
  o.stall_after_s = 0.5;
  o.frozen_after_s = 1.0;
  o.backoff_initial_s = 0.05;
  o.backoff_max_s = 0.2;
  o.v4l2_format = "yuyv";
  return o;
}

detail::PictureLinkFactory FakeLinks(std::shared_ptr<FakeCamera> camera) {
  return [camera](const LiveSourceOptions& o, std::function<bool()> interrupt) {
    return detail::OpenV4l2Link(o, std::move(interrupt), std::make_unique<FakeDevice>(camera));
  };
}

TEST(V4l2Source, DeliversFramesStampedOnTheCamerasClock) {
  auto camera = std::make_shared<FakeCamera>();
  camera->feed = true;
  auto o = SourceOptions();
  o.keep_color = true;
  LiveSource source(o, FakeLinks(camera));
  TimeNs last = 0;
  for (int i = 0; i < 20; ++i) {
    const auto f = source.Next();
    ASSERT_TRUE(f) << source.health().last_error;
    EXPECT_EQ(f->index, i);
    EXPECT_EQ(f->plane.size(), cv::Size(kW, kH));
    EXPECT_EQ(f->color.type(), CV_8UC3);
    EXPECT_GT(f->utc, last);
    // Captured a few ms before it was delivered.
    EXPECT_LT(std::abs(ToSeconds(NowUtc() - f->utc)), 0.1);
    last = f->utc;
  }
  const auto h = source.health();
  EXPECT_EQ(h.state, LinkState::kStreaming);
  EXPECT_EQ(h.frames, 20);
  EXPECT_EQ(h.connects, 1);
  EXPECT_TRUE(h.stream_clock);
}

TEST(V4l2Source, AStallIsDetectedAndTheCameraReconnected) {
  auto camera = std::make_shared<FakeCamera>();
  camera->feed = true;
  LiveSource source(SourceOptions(), FakeLinks(camera));
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(source.Next()) << source.health().last_error;
  {
    const std::lock_guard lock(camera->mutex);
    camera->feed = false;
  }
  SourceReader reader(source);
  const double detected_s = WaitFor([&] { return source.health().stalls >= 1; }, 5);
  ASSERT_GE(detected_s, 0) << source.health().last_error;
  EXPECT_NE(source.health().last_error.find("stalled"), std::string::npos);
  {
    const std::lock_guard lock(camera->mutex);
    camera->feed = true;
  }
  EXPECT_GE(WaitFor([&] { return reader.frames >= 5; }, 5), 0) << source.health().last_error;
  reader.Stop();
  const auto h = source.health();
  EXPECT_EQ(h.state, LinkState::kStopped);
  EXPECT_GE(h.connects, 2);
  EXPECT_GE(camera->opens, 2);
  EXPECT_FALSE(camera->open);  // the link was dropped at the stop
}

TEST(V4l2Source, AnUnpluggedCameraIsALossAndIsReconnectedWhenBack) {
  auto camera = std::make_shared<FakeCamera>();
  camera->feed = true;
  LiveSource source(SourceOptions(), FakeLinks(camera));
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(source.Next()) << source.health().last_error;
  camera->Vanish();
  SourceReader reader(source);
  ASSERT_GE(WaitFor([&] { return source.health().closed >= 1; }, 5), 0);
  EXPECT_NE(source.health().last_error.find("the device is gone"), std::string::npos)
      << source.health().last_error;
  // Gone, it cannot be opened either: failed attempts, with backoff.
  ASSERT_GE(WaitFor([&] { return source.health().failed_opens >= 2; }, 5), 0);
  {
    const std::lock_guard lock(camera->mutex);
    camera->gone = false;
  }
  EXPECT_GE(WaitFor([&] { return reader.frames >= 3; }, 5), 0) << source.health().last_error;
  reader.Stop();
  const auto h = source.health();
  EXPECT_EQ(h.losses, 1);
  EXPECT_EQ(h.connects, 2);
}

TEST(V4l2Source, BrokenBuffersAreSkippedAndCountedInTheHealth) {
  auto camera = std::make_shared<FakeCamera>();
  LiveSource source(SourceOptions(), FakeLinks(camera));
  SourceReader reader(source);
  ASSERT_GE(WaitFor([&] { return camera->Streaming(); }, 5), 0);
  camera->Push(KnownPicture(1), V4L2_BUF_FLAG_ERROR);
  camera->Push(KnownPicture(2));
  camera->PushData(std::vector<std::uint8_t>(100, 0));  // short
  camera->Push(KnownPicture(3));
  ASSERT_GE(WaitFor([&] { return reader.frames >= 2; }, 5), 0) << source.health().last_error;
  const auto h = source.health();
  EXPECT_EQ(h.skipped, 2);
  EXPECT_EQ(h.frames, 2);
  EXPECT_EQ(h.losses, 0);
}

TEST(V4l2Source, InterruptEndsAWaitForAPicturePromptly) {
  auto camera = std::make_shared<FakeCamera>();
  auto o = SourceOptions();
  o.stall_after_s = 60;  // only Interrupt() can end the wait
  LiveSource source(o, FakeLinks(camera));
  SourceReader reader(source);
  ASSERT_GE(WaitFor([&] { return camera->Streaming(); }, 5), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const auto t0 = Steady::now();
  reader.Stop();
  EXPECT_LT(Since(t0), 5.0);
  EXPECT_TRUE(reader.ended);
  EXPECT_EQ(reader.frames, 0);
}

// The real libv4l2 layer.

TEST(V4l2Source, AMissingDeviceIsRetriedWithAClearErrorAndInterruptEndsTheWait) {
  LiveSource source(SourceOptions("v4l2:///dev/nonexistent"));
  SourceReader reader(source);
  ASSERT_GE(WaitFor([&] { return source.health().failed_opens >= 2; }, 5), 0);
  const auto h = source.health();
  EXPECT_EQ(h.last_error, "/dev/nonexistent: cannot open: No such file or directory");
  EXPECT_EQ(h.frames, 0);
  const auto t0 = Steady::now();
  reader.Stop();
  EXPECT_LT(Since(t0), 5.0);
  EXPECT_TRUE(reader.ended);
}

TEST(V4l2Source, ARealCameraDeliversWhenThereIsOne) {
  if (!std::filesystem::exists("/dev/video0")) GTEST_SKIP() << "no V4L2 device on this machine";
  auto o = SourceOptions("/dev/video0");
  o.size = {640, 480};
  o.v4l2_format = "auto";
  o.open_timeout_s = 5;
  o.stall_after_s = 5;
  LiveSource source(o);
  SourceReader reader(source);
  WaitFor([&] { return reader.frames >= 5 || source.health().failed_opens >= 1; }, 15);
  reader.Stop();
  const auto h = source.health();
  if (h.frames == 0 && h.last_error.find("calibration's size") != std::string::npos)
    GTEST_SKIP() << "the camera does not capture 640x480: " << h.last_error;
  EXPECT_GE(h.frames, 5) << h.last_error;
}

TEST(V4l2Source, UrlsAndBadOptionsNameTheField) {
  EXPECT_EQ(detail::V4l2DevicePath("v4l2:///dev/video0"), "/dev/video0");
  EXPECT_EQ(detail::V4l2DevicePath("/dev/v4l/by-id/usb-cam-video-index0"),
            "/dev/v4l/by-id/usb-cam-video-index0");
  EXPECT_EQ(detail::V4l2DevicePath("v4l2://dev/video0"), "");
  EXPECT_FALSE(detail::V4l2DevicePath("rtsp://10.0.0.5/stream"));
  EXPECT_TRUE(SourceOptions().Validate().empty());
  auto o = SourceOptions();
  o.v4l2_format = "h264";
  EXPECT_NE(o.Validate().find("v4l2_format"), std::string::npos);
  EXPECT_THROW(LiveSource{o}, ConfigError);
  o = SourceOptions("v4l2://video0");
  EXPECT_NE(o.Validate().find("url"), std::string::npos);
}

}  // namespace
}  // namespace deptrack::video
