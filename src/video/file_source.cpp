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
#include "video/av_decoder.hpp"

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

class VideoFileSource final : public FrameSource {
 public:
  VideoFileSource(const std::string& path, const VideoFileOptions& options)
      : path_(path), keep_color_(options.keep_color) {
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
    detail::AvDecoderOptions o;
    o.plane = options.plane;
    o.threads = DecoderThreads(options.decoder_threads);
    decoder_ = std::make_unique<detail::AvDecoder>(path, path, o);
    if (!decoder_->Decode(0))
      throw InputError(path + ": contains no decodable frames (empty or corrupt video)");
    size_ = {decoder_->width(), decoder_->height()};
    have_frame_ = true;
    // The sidecar has one row per frame: any difference from the container's
    // count means the two files do not belong together (or one is cut off).
    expected_ = decoder_->ContainerFrameCount();
    const auto n_stamps = static_cast<std::int64_t>(stamps_.size());
    if (expected_ > 0 && expected_ != n_stamps) {
      throw InputError(fmt::format(
          "{}: {} frame stamps, but the video {} has {} frames ({} stamps); the sidecar must have "
          "one row per frame",
          stamps_path, n_stamps, path, expected_, expected_ > n_stamps ? "too few" : "too many"));
    }
    if (expected_ < 0) expected_ = n_stamps;
  }

  std::optional<Frame> Next() override {
    if (!have_frame_ && !decoder_->Decode(next_)) {
      if (next_ < static_cast<std::int64_t>(stamps_.size()) && next_ < expected_)
        throw InputError(
            fmt::format("{}: truncated or corrupt: decoding stopped after frame {} of {}", path_,
                        next_, expected_));
      return std::nullopt;
    }
    have_frame_ = false;
    if (decoder_->width() != size_.width || decoder_->height() != size_.height)
      throw InputError(fmt::format("{}: frame {} is {}x{}, the video started at {}x{}", path_,
                                   next_, decoder_->width(), decoder_->height(), size_.width,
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
    decoder_->TakePlane(f.plane, next_, keep_color_ ? &f.color : nullptr);
    ++next_;
    return f;
  }

  camera::ImageSize size() const override { return size_; }
  std::int64_t expected_frames() const override { return expected_; }
  TimeBase time_base() const override { return base_; }
  std::string description() const override { return path_; }

 private:
  std::string path_;
  bool keep_color_ = false;
  std::unique_ptr<detail::AvDecoder> decoder_;
  bool have_frame_ = false;  // the decoder holds a picture not yet returned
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
