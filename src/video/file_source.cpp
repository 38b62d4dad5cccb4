// Recorded video files as a FrameSource: FFmpeg (through OpenCV) decodes,
// the sidecar gives each frame its UTC stamp.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "deptrack/core/error.hpp"
#include "deptrack/video/source.hpp"
#include "deptrack/video/stamps.hpp"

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

namespace {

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
    if (!capture_.open(path, cv::CAP_FFMPEG) || !capture_.isOpened())
      throw InputError(path + ": cannot be decoded (not a video, or a codec FFmpeg lacks)");
    if (!capture_.read(first_) || first_.empty())
      throw InputError(path + ": contains no decodable frames (empty or corrupt video)");
    size_ = {first_.cols, first_.rows};
    const double reported = capture_.get(cv::CAP_PROP_FRAME_COUNT);
    expected_ = reported > 0 ? static_cast<std::int64_t>(reported) : -1;
    // The sidecar has one row per frame: any difference from the container's
    // count means the two files do not belong together (or one is cut off).
    const auto n_stamps = static_cast<std::int64_t>(stamps_.size());
    if (expected_ > 0 && expected_ != n_stamps) {
      throw InputError(fmt::format(
          "{}: {} frame stamps, but the video {} has {} frames ({} stamps); the sidecar must have "
          "one row per frame",
          stamps_path, n_stamps, path, expected_, expected_ > n_stamps ? "too few" : "too many"));
    }
    if (expected_ < 0) expected_ = static_cast<std::int64_t>(stamps_.size());
  }

  std::optional<Frame> Next() override {
    cv::Mat image;
    if (!first_.empty()) {
      image = std::move(first_);
      first_.release();
    } else if (!capture_.read(image) || image.empty()) {
      if (next_ < static_cast<std::int64_t>(stamps_.size()) && next_ < expected_)
        throw InputError(
            fmt::format("{}: truncated or corrupt: decoding stopped after frame {} of {}", path_,
                        next_, expected_));
      return std::nullopt;
    }
    if (image.cols != size_.width || image.rows != size_.height)
      throw InputError(fmt::format("{}: frame {} is {}x{}, the video started at {}x{}", path_,
                                   next_, image.cols, image.rows, size_.width, size_.height));
    if (next_ >= static_cast<std::int64_t>(stamps_.size()))
      throw InputError(fmt::format("{}: frame {} has no stamp (the sidecar ends at {} frames)",
                                   path_, next_, stamps_.size()));
    // The i-th decoded frame is the sidecar's i-th row; its frame number
    // may skip (frames the camera dropped).
    Frame f;
    f.index = stamps_[static_cast<size_t>(next_)].frame;
    f.utc = stamps_[static_cast<size_t>(next_)].utc;
    f.plane = ExtractPlane(image, plane_);
    ++next_;
    return f;
  }

  camera::ImageSize size() const override { return size_; }
  std::int64_t expected_frames() const override { return expected_; }
  TimeBase time_base() const override { return base_; }
  std::string description() const override { return path_; }

 private:
  std::string path_;
  Plane plane_;
  cv::VideoCapture capture_;
  cv::Mat first_;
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
