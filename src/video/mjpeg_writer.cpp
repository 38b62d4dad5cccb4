#include "deptrack/video/mjpeg_writer.hpp"

#include <fmt/core.h>

#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "deptrack/core/error.hpp"

extern "C" {
#include <libavformat/avformat.h>
#include <libavutil/error.h>
}

namespace deptrack::video {
namespace {
std::string AvError(int code) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(code, buf, sizeof buf);
  return buf;
}
}  // namespace

struct MjpegAviWriter::Impl {
  std::string path;
  cv::Size size;
  int quality = 90;
  AVFormatContext* format = nullptr;
  AVStream* stream = nullptr;
  AVRational frame_time{1, 15};
  std::int64_t frames = 0;
  bool open = false;
  std::vector<uchar> jpeg;

  ~Impl() { Release(); }
  void Release() {
    if (format) {
      if (format->pb) avio_closep(&format->pb);
      avformat_free_context(format);
      format = nullptr;
    }
    open = false;
  }
  [[noreturn]] void Fail(const std::string& what, int code) {
    Release();
    throw InputError(fmt::format("{}: cannot write the video ({}: {})", path, what, AvError(code)));
  }
};

MjpegAviWriter::MjpegAviWriter(const std::string& path, cv::Size size, double fps, int quality)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.path = path;
  m.size = size;
  m.quality = quality;
  if (!(fps > 0) || size.width <= 0 || size.height <= 0 || quality < 1 || quality > 100)
    throw InputError(fmt::format("{}: cannot write a {}x{} video at {} fps, quality {}", path,
                                 size.width, size.height, fps, quality));
  int rc = avformat_alloc_output_context2(&m.format, nullptr, "avi", path.c_str());
  if (rc < 0 || !m.format) m.Fail("no AVI muxer", rc);
  m.stream = avformat_new_stream(m.format, nullptr);
  if (!m.stream) m.Fail("new stream", AVERROR(ENOMEM));
  AVCodecParameters* par = m.stream->codecpar;
  par->codec_type = AVMEDIA_TYPE_VIDEO;
  par->codec_id = AV_CODEC_ID_MJPEG;
  par->codec_tag = MKTAG('M', 'J', 'P', 'G');
  par->width = size.width;
  par->height = size.height;
  par->format = AV_PIX_FMT_YUVJ420P;
  const AVRational rate = av_d2q(fps, 1 << 20);
  m.frame_time = av_inv_q(rate);
  m.stream->time_base = m.frame_time;
  m.stream->avg_frame_rate = rate;
  m.stream->r_frame_rate = rate;
  rc = avio_open(&m.format->pb, path.c_str(), AVIO_FLAG_WRITE);
  if (rc < 0) m.Fail("open", rc);
  rc = avformat_write_header(m.format, nullptr);
  if (rc < 0) m.Fail("header", rc);
  m.open = true;
}

MjpegAviWriter::~MjpegAviWriter() {
  try {
    Close();
  } catch (const InputError&) {
    // The destructor cannot report it; Close() called explicitly does.
  }
}

void MjpegAviWriter::Write(const cv::Mat& frame) {
  Impl& m = *impl_;
  if (!m.open) throw InputError(m.path + ": the video is closed");
  if (frame.size() != m.size || (frame.type() != CV_8UC3 && frame.type() != CV_8UC1))
    throw InputError(fmt::format("{}: frame {} is {}x{}, not the video's {}x{} 8-bit image", m.path,
                                 m.frames, frame.cols, frame.rows, m.size.width, m.size.height));
  if (!cv::imencode(".jpg", frame, m.jpeg, {cv::IMWRITE_JPEG_QUALITY, m.quality}))
    throw InputError(fmt::format("{}: frame {} could not be JPEG-encoded", m.path, m.frames));
  AVPacket* pkt = av_packet_alloc();
  if (!pkt) m.Fail("packet", AVERROR(ENOMEM));
  pkt->data = m.jpeg.data();
  pkt->size = static_cast<int>(m.jpeg.size());
  pkt->stream_index = m.stream->index;
  pkt->flags |= AV_PKT_FLAG_KEY;
  pkt->pts = pkt->dts = av_rescale_q(m.frames, m.frame_time, m.stream->time_base);
  pkt->duration = av_rescale_q(1, m.frame_time, m.stream->time_base);
  const int rc = av_write_frame(m.format, pkt);
  av_packet_free(&pkt);
  if (rc < 0) m.Fail(fmt::format("frame {}", m.frames), rc);
  ++m.frames;
}

void MjpegAviWriter::Close() {
  Impl& m = *impl_;
  if (!m.open) return;
  const int rc = av_write_trailer(m.format);
  if (rc < 0) m.Fail("index", rc);
  if (m.format->pb) {
    avio_flush(m.format->pb);
    if (m.format->pb->error < 0) m.Fail("close", m.format->pb->error);
  }
  m.Release();
}

}  // namespace deptrack::video
