#include "video/picture_link.hpp"

#include "video/av_decoder.hpp"
#include "video/v4l2_link.hpp"

namespace deptrack::video::detail {
namespace {

// A network camera (or anything else libavformat opens from a URL).
class AvLink final : public PictureLink {
 public:
  AvLink(const LiveSourceOptions& o, std::function<bool()> interrupt)
      : decoder_(o.url, RedactCredentials(o.url), DecoderOptions(o, std::move(interrupt))) {}

  bool Read(std::int64_t frame) override { return decoder_.Decode(frame); }
  int width() const override { return decoder_.width(); }
  int height() const override { return decoder_.height(); }
  std::optional<TimeNs> StreamUtc() const override { return decoder_.StreamUtc(); }
  void TakePlane(cv::Mat& plane, std::int64_t frame, cv::Mat* color) override {
    decoder_.TakePlane(plane, frame, color);
  }

 private:
  static AvDecoderOptions DecoderOptions(const LiveSourceOptions& o,
                                         std::function<bool()> interrupt) {
    AvDecoderOptions d;
    d.plane = o.plane;
    d.threads = 1;
    d.interrupt = std::move(interrupt);
    if (o.url.rfind("rtsp", 0) == 0) d.format_options["rtsp_transport"] = o.rtsp_transport;
    // Enough to find one picture's parameters, not seconds of stream.
    d.format_options["analyzeduration"] = "1000000";
    d.format_options["probesize"] = "2000000";
    return d;
  }

  AvDecoder decoder_;
};

}  // namespace

std::optional<std::string> V4l2DevicePath(const std::string& url) {
  constexpr std::string_view kScheme = "v4l2://";
  if (url.rfind(kScheme, 0) == 0) {
    std::string path = url.substr(kScheme.size());
    return path.empty() || path.front() != '/' ? std::string() : path;
  }
  if (url.rfind("/dev/", 0) == 0) return url;
  return std::nullopt;
}

std::unique_ptr<PictureLink> OpenPictureLink(const LiveSourceOptions& options,
                                             std::function<bool()> interrupt) {
  if (V4l2DevicePath(options.url))
    return OpenV4l2Link(options, std::move(interrupt), SystemV4l2Device());
  return std::make_unique<AvLink>(options, std::move(interrupt));
}

}  // namespace deptrack::video::detail
