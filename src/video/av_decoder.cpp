// libavformat + libavcodec decoding to one plane (av_decoder.hpp).
#include "video/av_decoder.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdarg>
#include <cstring>
#include <mutex>
#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/imgproc.hpp>

#include "deptrack/core/error.hpp"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/error.h>
#include <libavutil/pixdesc.h>
#include <libswscale/swscale.h>
}

namespace deptrack::video::detail {
namespace {
constexpr std::size_t kPoolSize = 64;

// FFmpeg's own messages go to our log, at debug level: each failure they
// describe also ends in one of our messages (with the camera's name and
// without credentials), so on the console and in the journal they would
// only repeat it.
void LogFromFfmpeg(void* avcl, int level, const char* format, va_list args) {
  if (level > AV_LOG_WARNING || !spdlog::should_log(spdlog::level::debug)) return;
  char line[1024];
  int prefix = 1;
  av_log_format_line2(avcl, level, format, args, line, sizeof line, &prefix);
  std::string_view text(line);
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.remove_suffix(1);
  spdlog::debug("ffmpeg: {}", RedactCredentials(text));
}

void RouteFfmpegLog() {
  static std::once_flag once;
  std::call_once(once, [] { av_log_set_callback(&LogFromFfmpeg); });
}
}  // namespace

std::string RedactCredentials(std::string_view text) {
  std::string out;
  std::size_t pos = 0;
  for (;;) {
    const std::size_t scheme = text.find("://", pos);
    if (scheme == std::string_view::npos) break;
    const std::size_t start = scheme + 3;
    std::size_t end = start;
    while (end < text.size() &&
           std::string_view("/?# \t\r\n").find(text[end]) == std::string_view::npos)
      ++end;
    const std::string_view authority = text.substr(start, end - start);
    const std::size_t at = authority.rfind('@');
    const std::size_t colon = authority.find(':');
    out += text.substr(pos, start - pos);
    if (at != std::string_view::npos && colon != std::string_view::npos && colon < at) {
      out += authority.substr(0, colon + 1);
      out += "***";
      out += authority.substr(at);
    } else {
      out += authority;
    }
    pos = end;
  }
  out += text.substr(pos);
  return out;
}

std::string AvError(int code) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(code, buf, sizeof buf);
  return buf;
}

namespace {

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

}  // namespace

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

AvDecoder::AvDecoder(const std::string& url, std::string name, const AvDecoderOptions& options)
    : name_(std::move(name)),
      plane_(options.plane),
      interrupt_(options.interrupt),
      yuv_(std::make_unique<YuvPlaneConverter>()) {
  RouteFfmpegLog();
  try {
    Open(url, options);
  } catch (...) {
    Release();
    throw;
  }
}

AvDecoder::~AvDecoder() { Release(); }

int AvDecoder::OnInterrupt(void* self) {
  const auto* d = static_cast<const AvDecoder*>(self);
  return d->interrupt_ && d->interrupt_() ? 1 : 0;
}

void AvDecoder::Fail(const std::string& what, int code) const {
  throw InputError(fmt::format("{}: {} ({})", name_, what, AvError(code)));
}

int AvDecoder::width() const { return frame_->width; }
int AvDecoder::height() const { return frame_->height; }

std::optional<TimeNs> AvDecoder::StreamUtc() const {
  if (format_->start_time_realtime == AV_NOPTS_VALUE || format_->start_time_realtime <= 0)
    return std::nullopt;
  const std::int64_t pts = frame_->best_effort_timestamp;
  if (pts == AV_NOPTS_VALUE) return std::nullopt;
  const AVRational tb = format_->streams[stream_]->time_base;
  const std::int64_t ns = av_rescale_q(pts, tb, AVRational{1, 1'000'000'000});
  return format_->start_time_realtime * 1000 + ns;
}

void AvDecoder::Open(const std::string& url, const AvDecoderOptions& options) {
  format_ = avformat_alloc_context();
  if (!format_) Fail("cannot be opened", AVERROR(ENOMEM));
  if (interrupt_) {
    format_->interrupt_callback.callback = &AvDecoder::OnInterrupt;
    format_->interrupt_callback.opaque = this;
  }
  AVDictionary* dict = nullptr;
  for (const auto& [k, v] : options.format_options) av_dict_set(&dict, k.c_str(), v.c_str(), 0);
  int rc = avformat_open_input(&format_, url.c_str(), nullptr, &dict);
  av_dict_free(&dict);
  if (rc < 0) {
    format_ = nullptr;  // freed by avformat_open_input
    Fail(interrupt_ && interrupt_() ? "cannot be opened: timed out or interrupted"
                                    : "cannot be decoded: not a video FFmpeg can read",
         rc);
  }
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
  decoder_->thread_count = options.threads;
  decoder_->thread_type = FF_THREAD_FRAME | FF_THREAD_SLICE;
  rc = avcodec_open2(decoder_, codec, nullptr);
  if (rc < 0) Fail(fmt::format("cannot be decoded: the {} decoder refused it", codec->name), rc);
  packet_ = av_packet_alloc();
  frame_ = av_frame_alloc();
  if (!packet_ || !frame_) Fail("cannot be decoded", AVERROR(ENOMEM));
}

void AvDecoder::Release() {
  if (sws_) sws_freeContext(sws_);
  sws_ = nullptr;
  if (color_sws_) sws_freeContext(color_sws_);
  color_sws_ = nullptr;
  av_frame_free(&frame_);
  av_frame_free(&converted_);
  av_packet_free(&packet_);
  avcodec_free_context(&decoder_);
  if (format_) avformat_close_input(&format_);
}

// The container's frame count (as OpenCV reported it: the stream's count,
// else duration × frame rate), -1 when it has neither.
std::int64_t AvDecoder::ContainerFrameCount() const {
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
bool AvDecoder::Decode(std::int64_t next_) {
  for (;;) {
    int rc = avcodec_receive_frame(decoder_, frame_);
    if (rc == 0) return true;
    if (rc == AVERROR_EOF) return false;
    if (rc != AVERROR(EAGAIN)) Fail(fmt::format("corrupt: frame {} cannot be decoded", next_), rc);
    if (flushing_) return false;
    rc = av_read_frame(format_, packet_);
    if (rc == AVERROR_EOF) {
      flushing_ = true;
      avcodec_send_packet(decoder_, nullptr);
      continue;
    }
    if (rc < 0)
      Fail(fmt::format("{} after frame {}",
                       interrupt_ && interrupt_() ? "timed out or interrupted" : "cannot be read",
                       next_),
           rc);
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

void AvDecoder::TakeColor(cv::Mat& out, std::int64_t next_) {
  color_sws_ = sws_getCachedContext(
      color_sws_, frame_->width, frame_->height, static_cast<AVPixelFormat>(frame_->format),
      frame_->width, frame_->height, AV_PIX_FMT_BGR24, SWS_BILINEAR, nullptr, nullptr, nullptr);
  if (!color_sws_) {
    const auto* desc = av_pix_fmt_desc_get(static_cast<AVPixelFormat>(frame_->format));
    throw InputError(fmt::format("{}: frame {}: pixel format {} cannot be converted to colour",
                                 name_, next_, desc ? desc->name : "?"));
  }
  out.create(frame_->height, frame_->width, CV_8UC3);
  std::uint8_t* dst[4] = {out.data, nullptr, nullptr, nullptr};
  int dst_stride[4] = {static_cast<int>(out.step[0]), 0, 0, 0};
  sws_scale(color_sws_, frame_->data, frame_->linesize, 0, frame_->height, dst, dst_stride);
}

void AvDecoder::TakePlane(cv::Mat& out, std::int64_t next_, cv::Mat* color) {
  if (color) TakeColor(*color, next_);
  const auto* desc = av_pix_fmt_desc_get(static_cast<AVPixelFormat>(frame_->format));
  out = PooledPlane(frame_->height, frame_->width);
  if (IsPlanarYuv8(desc)) {
    yuv_->Configure(plane_, IsFullRange(frame_), frame_->colorspace);
    yuv_->Convert(frame_, desc, out);
    av_frame_unref(frame_);
    return;
  }
  // RGB, packed or high-bit-depth formats: libswscale to planar GBR (or
  // grey), then the one plane.
  const AVPixelFormat target = plane_ == Plane::kGray ? AV_PIX_FMT_GRAY8 : AV_PIX_FMT_GBRP;
  sws_ = sws_getCachedContext(sws_, frame_->width, frame_->height,
                              static_cast<AVPixelFormat>(frame_->format), frame_->width,
                              frame_->height, target, SWS_POINT, nullptr, nullptr, nullptr);
  if (!sws_)
    throw InputError(fmt::format("{}: frame {}: pixel format {} cannot be converted", name_, next_,
                                 desc ? desc->name : "?"));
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
  av_frame_unref(frame_);
}

// A plane buffer nobody holds any more (the tracker and the queues drop
// their references as frames age), else a new one: writing into memory
// already mapped saves a page fault per 4 KiB on every frame. A buffer's
// reference count is only raised by this thread, so a count of one (the
// pool's own) means it is free.
cv::Mat AvDecoder::PooledPlane(int rows, int cols) {
  for (auto& m : pool_) {
    if (m.rows == rows && m.cols == cols && __atomic_load_n(&m.u->refcount, __ATOMIC_ACQUIRE) == 1)
      return m;
  }
  cv::Mat m(rows, cols, CV_8UC1);
  if (pool_.size() < kPoolSize) pool_.push_back(m);
  return m;
}

}  // namespace deptrack::video::detail
