// Recorded video files as a FrameSource: libavformat demuxes, libavcodec
// decodes, and the tracker's plane is taken straight from the decoded
// picture (the luma plane as it is, or one colour plane computed from the
// YUV planes); the sidecar gives each frame its UTC stamp. No BGR image is
// ever made.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/imgproc.hpp>
#include <thread>
#include <vector>

#include "deptrack/core/error.hpp"
#include "deptrack/video/source.hpp"
#include "deptrack/video/stamps.hpp"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/error.h>
#include <libavutil/pixdesc.h>
#include <libswscale/swscale.h>
}

namespace deptrack::video {

Plane ParsePlane(std::string_view text, std::string_view what) {
  if (text == "green") return Plane::kGreen;
  if (text == "red") return Plane::kRed;
  if (text == "blue") return Plane::kBlue;
  if (text == "gray" || text == "grey") return Plane::kGray;
  throw ConfigError(fmt::format("{}: plane '{}' is not one of green, red, blue, gray", what, text));
}

std::string_view ToString(Plane p) {
  switch (p) {
    case Plane::kBlue:
      return "blue";
    case Plane::kGreen:
      return "green";
    case Plane::kRed:
      return "red";
    case Plane::kGray:
      return "gray";
  }
  return "?";
}

cv::Mat ExtractPlane(const cv::Mat& image, Plane plane) {
  if (image.channels() == 1) return image;
  if (plane == Plane::kGray) {
    cv::Mat gray;
    cv::cvtColor(image, gray, image.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
    return gray;
  }
  const int index = plane == Plane::kBlue ? 0 : (plane == Plane::kGreen ? 1 : 2);
  cv::Mat out;
  cv::extractChannel(image, out, index);
  return out;
}

int DecoderThreads(int requested) {
  if (requested > 0) return std::min(requested, 16);
  // Replay decodes one file per camera at once: on a small machine one
  // thread per decoder keeps the cores for the other camera and the
  // trackers; frame threads help only when cores are left over.
  const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
  return cores >= 8 ? 2 : 1;
}

namespace {

std::string AvError(int code) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(code, buf, sizeof buf);
  return buf;
}

// 8-bit planar YUV (or grey) as libavcodec decodes JPEG, H.264, ...: the
// planes can be read directly. Anything else goes through libswscale.
bool IsPlanarYuv8(const AVPixFmtDescriptor* d) {
  if (!d ||
      (d->flags & (AV_PIX_FMT_FLAG_RGB | AV_PIX_FMT_FLAG_PAL | AV_PIX_FMT_FLAG_BE |
                   AV_PIX_FMT_FLAG_BITSTREAM | AV_PIX_FMT_FLAG_HWACCEL | AV_PIX_FMT_FLAG_FLOAT)))
    return false;
  const int n = d->nb_components;
  if (n == 1 || n == 2) {  // grey (with alpha)
    return d->comp[0].plane == 0 && d->comp[0].depth == 8 && d->comp[0].step == 1 &&
           d->comp[0].offset == 0 && d->comp[0].shift == 0;
  }
  if (n < 3 || !(d->flags & AV_PIX_FMT_FLAG_PLANAR)) return false;
  for (int c = 0; c < 3; ++c) {
    const auto& comp = d->comp[c];
    if (comp.plane != c || comp.depth != 8 || comp.step != 1 || comp.offset != 0 || comp.shift != 0)
      return false;
  }
  return true;
}

bool IsFullRange(const AVFrame* f) {
  switch (f->format) {
    case AV_PIX_FMT_YUVJ420P:
    case AV_PIX_FMT_YUVJ422P:
    case AV_PIX_FMT_YUVJ444P:
    case AV_PIX_FMT_YUVJ440P:
    case AV_PIX_FMT_YUVJ411P:
      return true;
    default:
      return f->color_range == AVCOL_RANGE_JPEG;
  }
}

// One colour plane from Y, Cb, Cr: v = Y' + kb·(Cb − 128) + kr·(Cr − 128),
// with Y' = Y at full range and (Y − 16)·255/219 at video range (chroma then
// scaled by 255/224), rounded and clipped to 0..255; each chroma sample
// covers its (1 << log2_chroma_w) × (1 << log2_chroma_h) luma pixels (no
// chroma interpolation, as libswscale's unscaled YUV → RGB converters do).
// Fixed point with 16 fraction bits. kGray: the luma, brought to full range.
class YuvPlaneConverter {
 public:
  void Configure(Plane plane, bool full_range, AVColorSpace space) {
    if (configured_ && plane == plane_ && full_range == full_ && space == space_) return;
    configured_ = true;
    plane_ = plane;
    full_ = full_range;
    space_ = space;
    // R = Y + a·Cr, G = Y − b·Cb − c·Cr, B = Y + d·Cb (ITU-R BT.601 unless
    // the stream says BT.709).
    const bool bt709 = space == AVCOL_SPC_BT709;
    const double kr_y = bt709 ? 0.2126 : 0.299, kb_y = bt709 ? 0.0722 : 0.114;
    const double a = 2 * (1 - kr_y), d = 2 * (1 - kb_y);
    const double b = d * kb_y / (1 - kr_y - kb_y), c = a * kr_y / (1 - kr_y - kb_y);
    double kcb = 0, kcr = 0;
    switch (plane) {
      case Plane::kRed:
        kcr = a;
        break;
      case Plane::kGreen:
        kcb = -b;
        kcr = -c;
        break;
      case Plane::kBlue:
        kcb = d;
        break;
      case Plane::kGray:
        break;
    }
    const double ys = full_range ? 1.0 : 255.0 / 219.0;
    const double cs = full_range ? 1.0 : 255.0 / 224.0;
    constexpr double kOne = 65536.0;
    for (int v = 0; v < 256; ++v) {
      y_[v] = static_cast<std::int32_t>(std::lround(ys * (v - (full_range ? 0 : 16)) * kOne));
      cb_[v] = static_cast<std::int32_t>(std::lround(cs * kcb * (v - 128) * kOne));
      cr_[v] = static_cast<std::int32_t>(std::lround(cs * kcr * (v - 128) * kOne));
    }
    for (int v = 0; v < 256; ++v) {
      const std::int32_t x = (y_[v] + (1 << 15)) >> 16;
      lut_[v] = static_cast<uchar>(std::clamp(x, 0, 255));
    }
  }

  // `f` is 8-bit planar YUV or grey (IsPlanarYuv8); `out` is w × h CV_8UC1.
  void Convert(const AVFrame* f, const AVPixFmtDescriptor* d, cv::Mat& out) {
    const int w = f->width, h = f->height;
    const bool grey_only = d->nb_components < 3;
    if (plane_ == Plane::kGray || grey_only) {
      for (int y = 0; y < h; ++y) {
        const uchar* src = f->data[0] + static_cast<std::ptrdiff_t>(y) * f->linesize[0];
        uchar* dst = out.ptr<uchar>(y);
        if (full_) {
          std::memcpy(dst, src, static_cast<size_t>(w));
        } else {
          for (int x = 0; x < w; ++x) dst[x] = lut_[src[x]];
        }
      }
      return;
    }
    const int sx = d->log2_chroma_w, sy = d->log2_chroma_h;
    const int cw = (w + (1 << sx) - 1) >> sx;
    chroma_.resize(static_cast<size_t>(cw));
    delta_.resize(static_cast<size_t>(w));
    int chroma_row = -1;
    for (int y = 0; y < h; ++y) {
      const int cy = y >> sy;
      if (cy != chroma_row) {
        chroma_row = cy;
        const uchar* cb = f->data[1] + static_cast<std::ptrdiff_t>(cy) * f->linesize[1];
        const uchar* cr = f->data[2] + static_cast<std::ptrdiff_t>(cy) * f->linesize[2];
        for (int x = 0; x < cw; ++x) chroma_[x] = cb_[cb[x]] + cr_[cr[x]] + (1 << 15);
        // round(Y' + c) = Y' + floor(c + 1/2) for an integer Y' (exact at
        // full range; at video range Y' is the rounded full-range luma, so
        // the result may be one level off). One delta per chroma sample,
        // doubled in the loop below for 2:1 horizontal subsampling.
        if (sx == 1) {
          for (int x = 0; x < cw; ++x) delta_[x] = static_cast<std::int16_t>(chroma_[x] >> 16);
        } else {
          for (int x = 0; x < w; ++x) delta_[x] = static_cast<std::int16_t>(chroma_[x >> sx] >> 16);
        }
      }
      const uchar* src = f->data[0] + static_cast<std::ptrdiff_t>(y) * f->linesize[0];
      uchar* dst = out.ptr<uchar>(y);
      if (!full_) {  // the luma at full range first
        luma_.resize(static_cast<size_t>(w));
        for (int x = 0; x < w; ++x) luma_[x] = lut_[src[x]];
        src = luma_.data();
      }
      {
        const std::int16_t* dl = delta_.data();
        int x = 0;
#if CV_SIMD128
        for (; x + 16 <= w; x += 16) {
          cv::v_uint16x8 y0, y1;
          cv::v_expand(cv::v_load(src + x), y0, y1);
          cv::v_int16x8 d0, d1;
          if (sx == 1) {
            const cv::v_int16x8 half = cv::v_load(dl + x / 2);
            cv::v_zip(half, half, d0, d1);
          } else {
            d0 = cv::v_load(dl + x);
            d1 = cv::v_load(dl + x + 8);
          }
          const cv::v_int16x8 a = cv::v_reinterpret_as_s16(y0) + d0;
          const cv::v_int16x8 b = cv::v_reinterpret_as_s16(y1) + d1;
          cv::v_store(dst + x, cv::v_pack_u(a, b));
        }
#endif
        for (; x < w; ++x) {
          const int v = src[x] + dl[sx == 1 ? x / 2 : x];
          dst[x] = static_cast<uchar>(v < 0 ? 0 : (v > 255 ? 255 : v));
        }
      }
    }
  }

 private:
  bool configured_ = false;
  Plane plane_ = Plane::kGreen;
  bool full_ = true;
  AVColorSpace space_ = AVCOL_SPC_UNSPECIFIED;
  std::array<std::int32_t, 256> y_{}, cb_{}, cr_{};
  std::array<uchar, 256> lut_{};
  std::vector<std::int32_t> chroma_;
  std::vector<uchar> luma_;
  std::vector<std::int16_t> delta_;
};

class VideoFileSource final : public FrameSource {
 public:
  VideoFileSource(const std::string& path, const VideoFileOptions& options)
      : path_(path), plane_(options.plane) {
    namespace fs = std::filesystem;
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) throw InputError(path + ": video file not found");
    if (fs::file_size(path, ec) == 0) throw InputError(path + ": video file is empty (0 bytes)");
    const std::string stamps_path =
        options.stamps_path.empty() ? StampsPathFor(path) : options.stamps_path;
    auto stamps = ReadFrameStamps(stamps_path, &base_);
    for (const auto& d : stamps.rejected) spdlog::warn("{}", d.str());
    stamps_ = std::move(stamps.value);
    if (stamps_.empty()) throw InputError(stamps_path + ": no frame stamps");
    try {
      OpenDecoder(DecoderThreads(options.decoder_threads));
      if (!Decode())
        throw InputError(path + ": contains no decodable frames (empty or corrupt video)");
    } catch (...) {
      Release();
      throw;
    }
    size_ = {frame_->width, frame_->height};
    have_frame_ = true;
    // The sidecar has one row per frame: any difference from the container's
    // count means the two files do not belong together (or one is cut off).
    expected_ = ContainerFrameCount();
    const auto n_stamps = static_cast<std::int64_t>(stamps_.size());
    if (expected_ > 0 && expected_ != n_stamps) {
      Release();
      throw InputError(fmt::format(
          "{}: {} frame stamps, but the video {} has {} frames ({} stamps); the sidecar must have "
          "one row per frame",
          stamps_path, n_stamps, path, expected_, expected_ > n_stamps ? "too few" : "too many"));
    }
    if (expected_ < 0) expected_ = n_stamps;
  }

  ~VideoFileSource() override { Release(); }
  VideoFileSource(const VideoFileSource&) = delete;
  VideoFileSource& operator=(const VideoFileSource&) = delete;

  std::optional<Frame> Next() override {
    if (!have_frame_ && !Decode()) {
      if (next_ < static_cast<std::int64_t>(stamps_.size()) && next_ < expected_)
        throw InputError(
            fmt::format("{}: truncated or corrupt: decoding stopped after frame {} of {}", path_,
                        next_, expected_));
      return std::nullopt;
    }
    have_frame_ = false;
    if (frame_->width != size_.width || frame_->height != size_.height)
      throw InputError(fmt::format("{}: frame {} is {}x{}, the video started at {}x{}", path_,
                                   next_, frame_->width, frame_->height, size_.width,
                                   size_.height));
    if (next_ >= static_cast<std::int64_t>(stamps_.size()))
      throw InputError(fmt::format("{}: frame {} has no stamp (the sidecar ends at {} frames)",
                                   path_, next_, stamps_.size()));
    // The i-th decoded frame is the sidecar's i-th row; its frame number
    // may skip (frames the camera dropped).
    Frame f;
    f.index = stamps_[static_cast<size_t>(next_)].frame;
    f.utc = stamps_[static_cast<size_t>(next_)].utc;
    // A buffer of its own each frame: the tracker keeps earlier frames' planes.
    TakePlane(f.plane);
    av_frame_unref(frame_);
    ++next_;
    return f;
  }

  camera::ImageSize size() const override { return size_; }
  std::int64_t expected_frames() const override { return expected_; }
  TimeBase time_base() const override { return base_; }
  std::string description() const override { return path_; }

 private:
  [[noreturn]] void Fail(const std::string& what, int code) const {
    throw InputError(fmt::format("{}: {} ({})", path_, what, AvError(code)));
  }

  void OpenDecoder(int threads) {
    int rc = avformat_open_input(&format_, path_.c_str(), nullptr, nullptr);
    if (rc < 0) Fail("cannot be decoded: not a video FFmpeg can read", rc);
    rc = avformat_find_stream_info(format_, nullptr);
    if (rc < 0) Fail("cannot be decoded: no stream information", rc);
    const AVCodec* codec = nullptr;
    stream_ = av_find_best_stream(format_, AVMEDIA_TYPE_VIDEO, -1, -1, &codec, 0);
    if (stream_ == AVERROR_DECODER_NOT_FOUND)
      Fail("cannot be decoded: a codec FFmpeg lacks", stream_);
    if (stream_ < 0) Fail("cannot be decoded: no video stream", stream_);
    decoder_ = avcodec_alloc_context3(codec);
    if (!decoder_) Fail("cannot be decoded", AVERROR(ENOMEM));
    rc = avcodec_parameters_to_context(decoder_, format_->streams[stream_]->codecpar);
    if (rc < 0) Fail("cannot be decoded: codec parameters", rc);
    decoder_->thread_count = threads;
    decoder_->thread_type = FF_THREAD_FRAME | FF_THREAD_SLICE;
    rc = avcodec_open2(decoder_, codec, nullptr);
    if (rc < 0) Fail(fmt::format("cannot be decoded: the {} decoder refused it", codec->name), rc);
    packet_ = av_packet_alloc();
    frame_ = av_frame_alloc();
    if (!packet_ || !frame_) Fail("cannot be decoded", AVERROR(ENOMEM));
  }

  void Release() {
    if (sws_) sws_freeContext(sws_);
    sws_ = nullptr;
    av_frame_free(&frame_);
    av_frame_free(&converted_);
    av_packet_free(&packet_);
    avcodec_free_context(&decoder_);
    if (format_) avformat_close_input(&format_);
  }

  // The container's frame count (as OpenCV reported it: the stream's count,
  // else duration × frame rate), -1 when it has neither.
  std::int64_t ContainerFrameCount() const {
    const AVStream* s = format_->streams[stream_];
    if (s->nb_frames > 0) return s->nb_frames;
    AVRational rate = s->avg_frame_rate.num > 0 ? s->avg_frame_rate : s->r_frame_rate;
    double seconds = -1;
    if (s->duration > 0 && s->duration != AV_NOPTS_VALUE)
      seconds = static_cast<double>(s->duration) * av_q2d(s->time_base);
    else if (format_->duration > 0 && format_->duration != AV_NOPTS_VALUE)
      seconds = static_cast<double>(format_->duration) / AV_TIME_BASE;
    if (seconds <= 0 || rate.num <= 0 || rate.den <= 0) return -1;
    return static_cast<std::int64_t>(std::floor(seconds * av_q2d(rate) + 0.5));
  }

  // The next decoded picture into frame_; false at the regular end. Data the
  // decoder refuses is an InputError naming the frame.
  bool Decode() {
    for (;;) {
      int rc = avcodec_receive_frame(decoder_, frame_);
      if (rc == 0) return true;
      if (rc == AVERROR_EOF) return false;
      if (rc != AVERROR(EAGAIN))
        Fail(fmt::format("corrupt: frame {} cannot be decoded", next_), rc);
      if (flushing_) return false;
      rc = av_read_frame(format_, packet_);
      if (rc == AVERROR_EOF) {
        flushing_ = true;
        avcodec_send_packet(decoder_, nullptr);
        continue;
      }
      if (rc < 0) Fail(fmt::format("cannot be read after frame {}", next_), rc);
      if (packet_->stream_index != stream_) {
        av_packet_unref(packet_);
        continue;
      }
      rc = avcodec_send_packet(decoder_, packet_);
      av_packet_unref(packet_);
      if (rc < 0 && rc != AVERROR(EAGAIN))
        Fail(fmt::format("corrupt: frame {} cannot be decoded", next_), rc);
    }
  }

  void TakePlane(cv::Mat& out) {
    const auto* desc = av_pix_fmt_desc_get(static_cast<AVPixelFormat>(frame_->format));
    out = PooledPlane(frame_->height, frame_->width);
    if (IsPlanarYuv8(desc)) {
      yuv_.Configure(plane_, IsFullRange(frame_), frame_->colorspace);
      yuv_.Convert(frame_, desc, out);
      return;
    }
    // RGB, packed or high-bit-depth formats: libswscale to planar GBR (or
    // grey), then the one plane.
    const AVPixelFormat target = plane_ == Plane::kGray ? AV_PIX_FMT_GRAY8 : AV_PIX_FMT_GBRP;
    sws_ = sws_getCachedContext(sws_, frame_->width, frame_->height,
                                static_cast<AVPixelFormat>(frame_->format), frame_->width,
                                frame_->height, target, SWS_POINT, nullptr, nullptr, nullptr);
    if (!sws_)
      throw InputError(fmt::format("{}: frame {}: pixel format {} cannot be converted", path_,
                                   next_, desc ? desc->name : "?"));
    if (!converted_) converted_ = av_frame_alloc();
    if (!converted_ || converted_->width != frame_->width || converted_->height != frame_->height ||
        converted_->format != target) {
      av_frame_free(&converted_);
      converted_ = av_frame_alloc();
      if (!converted_) Fail("conversion", AVERROR(ENOMEM));
      converted_->width = frame_->width;
      converted_->height = frame_->height;
      converted_->format = target;
      const int rc = av_frame_get_buffer(converted_, 0);
      if (rc < 0) Fail("conversion", rc);
    }
    sws_scale(sws_, frame_->data, frame_->linesize, 0, frame_->height, converted_->data,
              converted_->linesize);
    // GBRP: data[0] green, data[1] blue, data[2] red.
    const int index = plane_ == Plane::kGray    ? 0
                      : plane_ == Plane::kGreen ? 0
                      : plane_ == Plane::kBlue  ? 1
                                                : 2;
    cv::Mat(frame_->height, frame_->width, CV_8UC1, converted_->data[index],
            static_cast<size_t>(converted_->linesize[index]))
        .copyTo(out);
  }

  // A plane buffer nobody holds any more (the tracker and the queues drop
  // their references as frames age), else a new one: writing into memory
  // already mapped saves a page fault per 4 KiB on every frame. A buffer's
  // reference count is only raised by this thread, so a count of one (the
  // pool's own) means it is free.
  cv::Mat PooledPlane(int rows, int cols) {
    for (auto& m : pool_) {
      if (m.rows == rows && m.cols == cols &&
          __atomic_load_n(&m.u->refcount, __ATOMIC_ACQUIRE) == 1)
        return m;
    }
    cv::Mat m(rows, cols, CV_8UC1);
    if (pool_.size() < kPoolSize) pool_.push_back(m);
    return m;
  }
  static constexpr size_t kPoolSize = 64;

  std::vector<cv::Mat> pool_;
  std::string path_;
  Plane plane_;
  AVFormatContext* format_ = nullptr;
  AVCodecContext* decoder_ = nullptr;
  AVPacket* packet_ = nullptr;
  AVFrame* frame_ = nullptr;
  AVFrame* converted_ = nullptr;
  SwsContext* sws_ = nullptr;
  YuvPlaneConverter yuv_;
  int stream_ = -1;
  bool flushing_ = false;
  bool have_frame_ = false;  // frame_ holds a decoded picture not yet returned
  std::vector<FrameStamp> stamps_;
  TimeBase base_ = TimeBase::kUnixEpoch;
  camera::ImageSize size_;
  std::int64_t expected_ = -1;
  std::int64_t next_ = 0;
};

}  // namespace

std::unique_ptr<FrameSource> OpenVideoFile(const std::string& path,
                                           const VideoFileOptions& options) {
  return std::make_unique<VideoFileSource>(path, options);
}

}  // namespace deptrack::video
