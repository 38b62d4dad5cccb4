#include "video/v4l2_link.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <libv4l2.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/mman.h>

#include <cerrno>
#include <chrono>
#include <ctime>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <system_error>
#include <thread>

#include "deptrack/core/error.hpp"
#include "deptrack/video/source.hpp"

namespace deptrack::video::detail {
namespace {

std::string ErrnoText(int error) { return std::generic_category().message(error); }

TimeNs ClockNs(clockid_t clock) {
  timespec t{};
  clock_gettime(clock, &t);
  return static_cast<TimeNs>(t.tv_sec) * kNsPerSecond + t.tv_nsec;
}

class SystemDevice final : public V4l2Device {
 public:
  int Open(const std::string& path) override {
    return v4l2_open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  }
  int Close(int fd) override { return v4l2_close(fd); }
  int Ioctl(int fd, unsigned long request, void* arg) override {
    int r = 0;
    do {
      r = v4l2_ioctl(fd, request, arg);
    } while (r == -1 && errno == EINTR);
    return r;
  }
  void* Mmap(int fd, std::size_t length, std::int64_t offset) override {
    return v4l2_mmap(nullptr, length, PROT_READ | PROT_WRITE, MAP_SHARED, fd, offset);
  }
  int Munmap(void* address, std::size_t length) override { return v4l2_munmap(address, length); }
  int WaitForBuffer(int fd, int timeout_ms) override {
    pollfd p{fd, POLLIN, 0};
    const int r = ::poll(&p, 1, timeout_ms);
    if (r < 0) return errno == EINTR ? 0 : -1;
    // POLLERR and POLLHUP count as ready too: DQBUF then says what is wrong
    // (ENODEV for an unplugged camera).
    return r;
  }
};

// A capture buffer of ours (memory-mapped), as the buffer ioctls take it.
v4l2_buffer MmapBuffer(std::uint32_t index) {
  v4l2_buffer b{};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  b.index = index;
  return b;
}

}  // namespace

TimeNs RealtimeMinusMonotonicNs() {
  // Two reads are not simultaneous: a thread preempted between them would
  // be off by the preemption. The realtime read bracketed by two monotonic
  // ones, the tightest of three tries, is off by half its bracket at most.
  TimeNs best = 0, best_width = std::numeric_limits<TimeNs>::max();
  for (int i = 0; i < 3; ++i) {
    const TimeNs m1 = ClockNs(CLOCK_MONOTONIC);
    const TimeNs r = ClockNs(CLOCK_REALTIME);
    const TimeNs m2 = ClockNs(CLOCK_MONOTONIC);
    if (m2 - m1 < best_width) {
      best_width = m2 - m1;
      best = r - (m1 + (m2 - m1) / 2);
    }
  }
  return best;
}

std::unique_ptr<V4l2Device> SystemV4l2Device() { return std::make_unique<SystemDevice>(); }

std::optional<V4l2Format> ParseV4l2Format(const std::string& text) {
  if (text == "auto") return V4l2Format::kAuto;
  if (text == "mjpeg") return V4l2Format::kMjpeg;
  if (text == "yuyv") return V4l2Format::kYuyv;
  return std::nullopt;
}

std::string FourccText(std::uint32_t fourcc) {
  std::string s;
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((fourcc >> (8 * i)) & 0xff);
    s += (c >= 0x20 && c < 0x7f) ? c : '?';
  }
  return s;
}

std::unique_ptr<PictureLink> OpenV4l2Link(const LiveSourceOptions& options,
                                          std::function<bool()> interrupt,
                                          std::unique_ptr<V4l2Device> device) {
  V4l2LinkOptions o;
  o.width = options.size.width;
  o.height = options.size.height;
  o.format = ParseV4l2Format(options.v4l2_format).value_or(V4l2Format::kAuto);
  o.plane = options.plane;
  o.keep_color = options.keep_color;
  o.interrupt = std::move(interrupt);
  return std::make_unique<V4l2Link>(V4l2DevicePath(options.url).value_or(options.url), o,
                                    std::move(device));
}

V4l2Link::V4l2Link(std::string path, const V4l2LinkOptions& options,
                   std::unique_ptr<V4l2Device> device)
    : path_(std::move(path)),
      device_(std::move(device)),
      interrupt_(options.interrupt),
      plane_(options.plane),
      keep_color_(options.keep_color) {
  try {
    Start(options);
  } catch (...) {
    Stop();
    throw;
  }
}

V4l2Link::~V4l2Link() { Stop(); }

void V4l2Link::Fail(const std::string& what, int error) const {
  if (error == ENODEV)
    throw InputError(fmt::format("{}: the device is gone ({})", path_, ErrnoText(error)));
  throw InputError(fmt::format("{}: {} failed: {}", path_, what, ErrnoText(error)));
}

void V4l2Link::Start(const V4l2LinkOptions& options) {
  fd_ = device_->Open(path_);
  if (fd_ < 0) {
    const int error = errno;
    throw InputError(fmt::format("{}: cannot open: {}", path_, ErrnoText(error)));
  }
  v4l2_capability cap{};
  if (device_->Ioctl(fd_, VIDIOC_QUERYCAP, &cap) < 0)
    Fail("VIDIOC_QUERYCAP (is it a V4L2 device?)", errno);
  // The capabilities of this node, not of the whole physical device (which
  // may have output or metadata nodes besides).
  const std::uint32_t caps =
      (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
  const auto card = std::string(reinterpret_cast<const char*>(cap.card),
                                strnlen(reinterpret_cast<const char*>(cap.card), sizeof cap.card));
  if (!(caps & V4L2_CAP_VIDEO_CAPTURE))
    throw InputError(fmt::format("{}: '{}' is not a video capture device", path_, card));
  if (!(caps & V4L2_CAP_STREAMING))
    throw InputError(fmt::format("{}: '{}' does not support streaming I/O", path_, card));
  SetFormat(options);

  v4l2_requestbuffers request{};
  request.count = kBuffers;
  request.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  request.memory = V4L2_MEMORY_MMAP;
  if (device_->Ioctl(fd_, VIDIOC_REQBUFS, &request) < 0) Fail("VIDIOC_REQBUFS", errno);
  // One buffer would leave the driver nothing to fill while we convert.
  if (request.count < 2)
    throw InputError(fmt::format("{}: the driver gives {} capture buffer(s), 2 are needed", path_,
                                 request.count));
  for (std::uint32_t i = 0; i < request.count; ++i) {
    v4l2_buffer buffer = MmapBuffer(i);
    if (device_->Ioctl(fd_, VIDIOC_QUERYBUF, &buffer) < 0)
      Fail(fmt::format("VIDIOC_QUERYBUF of buffer {}", i), errno);
    void* address = device_->Mmap(fd_, buffer.length, buffer.m.offset);
    if (address == MAP_FAILED) Fail(fmt::format("mmap of buffer {}", i), errno);
    mappings_.push_back({address, buffer.length});
  }
  for (std::uint32_t i = 0; i < request.count; ++i) {
    v4l2_buffer buffer = MmapBuffer(i);
    if (device_->Ioctl(fd_, VIDIOC_QBUF, &buffer) < 0)
      Fail(fmt::format("VIDIOC_QBUF of buffer {}", i), errno);
  }
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (device_->Ioctl(fd_, VIDIOC_STREAMON, &type) < 0) Fail("VIDIOC_STREAMON", errno);
  streaming_ = true;
}

void V4l2Link::SetFormat(const V4l2LinkOptions& options) {
  std::vector<std::uint32_t> wanted;
  if (options.format != V4l2Format::kYuyv) wanted.push_back(V4L2_PIX_FMT_MJPEG);
  if (options.format != V4l2Format::kMjpeg) wanted.push_back(V4L2_PIX_FMT_YUYV);
  std::string answers;
  for (const std::uint32_t fourcc : wanted) {
    v4l2_format format{};
    format.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    format.fmt.pix.width = static_cast<std::uint32_t>(options.width);
    format.fmt.pix.height = static_cast<std::uint32_t>(options.height);
    format.fmt.pix.pixelformat = fourcc;
    format.fmt.pix.field = V4L2_FIELD_ANY;
    if (device_->Ioctl(fd_, VIDIOC_S_FMT, &format) < 0)
      Fail(
          fmt::format("VIDIOC_S_FMT ({} {}x{})", FourccText(fourcc), options.width, options.height),
          errno);
    const v4l2_pix_format& pix = format.fmt.pix;
    // A driver answers what it can do instead of what was asked: another
    // size would be refused by LiveSource anyway, and another format is
    // one we cannot decode.
    if (pix.pixelformat == fourcc && static_cast<int>(pix.width) == options.width &&
        static_cast<int>(pix.height) == options.height) {
      pixel_format_ = fourcc;
      width_ = options.width;
      height_ = options.height;
      bytes_per_line_ =
          std::max<std::size_t>(pix.bytesperline, 2 * static_cast<std::size_t>(width_));
      return;
    }
    answers += fmt::format("{}asked for {} {}x{}, the driver answers {} {}x{}",
                           answers.empty() ? "" : "; ", FourccText(fourcc), options.width,
                           options.height, FourccText(pix.pixelformat), pix.width, pix.height);
  }
  throw InputError(fmt::format("{}: cannot capture at the calibration's size: {}", path_, answers));
}

bool V4l2Link::Read(std::int64_t) {
  for (;;) {
    if (interrupt_ && interrupt_())
      throw InputError(fmt::format("{}: no picture (the wait was ended)", path_));
    const int ready = device_->WaitForBuffer(fd_, kWaitSliceMs);
    if (ready < 0) Fail("waiting for a picture (poll)", errno);
    if (ready == 0) continue;
    v4l2_buffer buffer{};
    buffer.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buffer.memory = V4L2_MEMORY_MMAP;
    if (device_->Ioctl(fd_, VIDIOC_DQBUF, &buffer) < 0) {
      const int error = errno;
      if (error != EAGAIN) Fail("VIDIOC_DQBUF", error);
      // Ready but nothing to dequeue: a device reporting an error state
      // without saying which; do not spin on it until the deadline.
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      continue;
    }
    if (buffer.index >= mappings_.size())
      throw InputError(fmt::format("{}: the driver returned buffer {} of {}", path_, buffer.index,
                                   mappings_.size()));
    const Mapping& mapping = mappings_[buffer.index];
    const bool usable =
        !(buffer.flags & V4L2_BUF_FLAG_ERROR) &&
        TakeBuffer(mapping.address, std::min<std::size_t>(buffer.bytesused, mapping.length));
    if (usable) {
      if ((buffer.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC &&
          (buffer.timestamp.tv_sec != 0 || buffer.timestamp.tv_usec != 0)) {
        utc_ = static_cast<TimeNs>(buffer.timestamp.tv_sec) * kNsPerSecond +
               static_cast<TimeNs>(buffer.timestamp.tv_usec) * 1000 + RealtimeMinusMonotonicNs();
      } else {
        utc_.reset();
      }
    }
    // Back to the driver at once: the picture is ours now (copied or decoded).
    v4l2_buffer back = MmapBuffer(buffer.index);
    if (device_->Ioctl(fd_, VIDIOC_QBUF, &back) < 0) Fail("VIDIOC_QBUF", errno);
    if (!usable) {
      ++skipped_;
      continue;
    }
    return true;
  }
}

bool V4l2Link::TakeBuffer(const void* data, std::size_t bytes) {
  if (bytes == 0) return false;
  auto* pixels = const_cast<void*>(data);  // only read: cv::Mat has no const view
  if (pixel_format_ == V4L2_PIX_FMT_YUYV) {
    const std::size_t needed = bytes_per_line_ * static_cast<std::size_t>(height_ - 1) +
                               2 * static_cast<std::size_t>(width_);
    if (bytes < needed) return false;  // a short frame
    picture_ = cv::Mat(height_, width_, CV_8UC2, pixels, bytes_per_line_).clone();
    return true;
  }
  const cv::Mat jpeg(1, static_cast<int>(bytes), CV_8UC1, pixels);
  const bool gray_only = plane_ == Plane::kGray && !keep_color_;
  cv::Mat decoded;
  try {
    decoded = cv::imdecode(jpeg, gray_only ? cv::IMREAD_GRAYSCALE : cv::IMREAD_COLOR);
  } catch (const cv::Exception&) {
    return false;
  }
  if (decoded.empty()) return false;
  // A fresh buffer per picture (imdecode allocates): TakePlane may hand it
  // out as is.
  picture_ = decoded;
  return true;
}

void V4l2Link::TakePlane(cv::Mat& plane, std::int64_t, cv::Mat* color) {
  cv::Mat out;
  cv::Mat bgr;
  if (picture_.type() == CV_8UC2) {
    if (color || plane_ != Plane::kGray) cv::cvtColor(picture_, bgr, cv::COLOR_YUV2BGR_YUYV);
    // The Y samples are channel 0 of the interleaved Y0 U Y1 V pairs.
    if (plane_ == Plane::kGray)
      cv::extractChannel(picture_, out, 0);
    else
      out = ExtractPlane(bgr, plane_);
  } else if (picture_.channels() == 1) {
    out = picture_;
    if (color) cv::cvtColor(picture_, bgr, cv::COLOR_GRAY2BGR);
  } else {
    bgr = picture_;
    out = ExtractPlane(picture_, plane_);
  }
  plane = out;
  if (color) *color = bgr;
}

void V4l2Link::Stop() {
  if (streaming_) {
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    device_->Ioctl(fd_, VIDIOC_STREAMOFF, &type);  // a device that is gone cannot; closing frees it
    streaming_ = false;
  }
  for (const Mapping& m : mappings_) device_->Munmap(m.address, m.length);
  mappings_.clear();
  if (fd_ >= 0) device_->Close(fd_);
  fd_ = -1;
}

}  // namespace deptrack::video::detail
