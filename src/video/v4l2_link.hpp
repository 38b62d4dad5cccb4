#pragma once
// A USB/CSI camera through Video4Linux2 (internal to src/video/), in two
// layers so that the capture logic can be tested without a device:
//
//  - V4l2Device: the system calls, one to one (open, close, ioctl, mmap,
//    munmap, and poll for a filled buffer). The real one goes through
//    libv4l2, which also converts formats that some drivers alone offer
//    (Bayer, vendor-specific) to the ones asked for.
//  - V4l2Link: the capture protocol above it. QUERYCAP (a capture device
//    with streaming I/O), S_FMT at the calibration's size in MJPEG or YUYV,
//    four mmap buffers, STREAMON; per picture a wait bounded by the
//    interrupt callback, DQBUF, decode, QBUF; STREAMOFF, munmap and close
//    on destruction.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <string>
#include <vector>

#include "video/picture_link.hpp"

namespace deptrack::video::detail {

// Each call returns as the system call does: -1 (MAP_FAILED for Mmap) with
// errno set on failure.
class V4l2Device {
 public:
  virtual ~V4l2Device() = default;
  virtual int Open(const std::string& path) = 0;  // read-write, non-blocking
  virtual int Close(int fd) = 0;
  // Retried on EINTR.
  virtual int Ioctl(int fd, unsigned long request, void* arg) = 0;
  virtual void* Mmap(int fd, std::size_t length, std::int64_t offset) = 0;  // shared, read-write
  virtual int Munmap(void* address, std::size_t length) = 0;
  // Waits up to timeout_ms for a filled buffer: 1 when one may be dequeued
  // (or the device reports an error, which DQBUF then tells), 0 when the
  // time ran out or a signal came, -1 on failure.
  virtual int WaitForBuffer(int fd, int timeout_ms) = 0;
};

// The real device layer: libv4l2, and poll(2) on its descriptor.
std::unique_ptr<V4l2Device> SystemV4l2Device();

enum class V4l2Format { kAuto, kMjpeg, kYuyv };
// "auto", "mjpeg", "yuyv"; nullopt for anything else.
std::optional<V4l2Format> ParseV4l2Format(const std::string& text);

struct V4l2LinkOptions {
  int width = 0;  // the calibration's size, asked of the driver
  int height = 0;
  V4l2Format format = V4l2Format::kAuto;  // auto: MJPEG, else YUYV
  Plane plane = Plane::kGreen;
  bool keep_color = false;  // TakePlane will be asked for the BGR picture
  // Polled between waits of at most kWaitSliceMs: true ends Read().
  std::function<bool()> interrupt;
};

class V4l2Link final : public PictureLink {
 public:
  static constexpr int kBuffers = 4;
  static constexpr int kWaitSliceMs = 100;

  // Opens and starts `path` on `device`. Throws InputError naming the
  // device and what failed: it cannot be opened, is not a capture device
  // with streaming I/O, or its driver answers the requested size or format
  // with another (the message names both).
  V4l2Link(std::string path, const V4l2LinkOptions& options, std::unique_ptr<V4l2Device> device);
  ~V4l2Link() override;
  V4l2Link(const V4l2Link&) = delete;
  V4l2Link& operator=(const V4l2Link&) = delete;

  // Never false: a device does not end regularly. Buffers the driver flags
  // as erroneous, short YUYV buffers and JPEGs that do not decode are
  // skipped (skipped()); a device that is gone (ENODEV) or any other
  // failure throws InputError naming the device.
  bool Read(std::int64_t frame) override;
  int width() const override { return picture_.cols; }
  int height() const override { return picture_.rows; }
  // The buffer's capture time, when the driver stamps it on the monotonic
  // clock: brought to UTC by the offset between CLOCK_REALTIME and
  // CLOCK_MONOTONIC at the time it is dequeued.
  std::optional<TimeNs> StreamUtc() const override { return utc_; }
  void TakePlane(cv::Mat& plane, std::int64_t frame, cv::Mat* color) override;

  std::uint32_t pixel_format() const { return pixel_format_; }  // the negotiated fourcc
  std::int64_t skipped() const override { return skipped_; }

 private:
  struct Mapping {
    void* address = nullptr;
    std::size_t length = 0;
  };
  [[noreturn]] void Fail(const std::string& what, int error) const;
  void Start(const V4l2LinkOptions& options);
  void SetFormat(const V4l2LinkOptions& options);
  bool TakeBuffer(const void* data, std::size_t bytes);  // false: skip it
  void Stop();

  std::string path_;
  std::unique_ptr<V4l2Device> device_;
  std::function<bool()> interrupt_;
  Plane plane_;
  bool keep_color_;
  int fd_ = -1;
  bool streaming_ = false;
  std::vector<Mapping> mappings_;
  std::uint32_t pixel_format_ = 0;
  int width_ = 0;  // negotiated
  int height_ = 0;
  std::size_t bytes_per_line_ = 0;
  // The current picture: YUYV (CV_8UC2, a copy of the buffer), or the
  // decoded JPEG (BGR, or grey when only the grey plane is wanted).
  cv::Mat picture_;
  std::optional<TimeNs> utc_;
  std::int64_t skipped_ = 0;
};

// A V4L2 link for a LiveSource's options (url v4l2:///dev/... or
// /dev/..., size, plane, keep_color, v4l2_format) on `device`.
std::unique_ptr<PictureLink> OpenV4l2Link(const LiveSourceOptions& options,
                                          std::function<bool()> interrupt,
                                          std::unique_ptr<V4l2Device> device);

// A fourcc as its four characters ("MJPG"), for messages.
std::string FourccText(std::uint32_t fourcc);

// CLOCK_REALTIME − CLOCK_MONOTONIC now, ns: what brings a driver's
// monotonic capture stamp to UTC. Robust to a preemption between the reads.
TimeNs RealtimeMinusMonotonicNs();

}  // namespace deptrack::video::detail
