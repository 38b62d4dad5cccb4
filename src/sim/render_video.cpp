// Rendering a whole track to a video file and its timestamp sidecar.
#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <opencv2/videoio.hpp>
#include <optional>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/sim/render.hpp"
#include "deptrack/video/mjpeg_writer.hpp"

namespace deptrack::sim {
namespace {

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// Opens a writer for the codec; returns a description of what was tried
// when nothing opened. MJPEG uses OpenCV's own AVI muxer and encoder (always
// built in, honours the JPEG quality); H.264 needs FFmpeg with an encoder
// (libx264 or openh264), asked for under the fourccs FFmpeg maps to it.
std::string OpenWriter(cv::VideoWriter& writer, const std::string& path, const std::string& codec,
                       double fps, cv::Size size, int quality) {
  if (codec == "mjpg") {
    // Not through cv::VideoWriter: see video/mjpeg_writer.hpp.
    try {
      video::MjpegAviWriter probe(path, size, fps, quality);
      probe.Write(cv::Mat(size, CV_8UC3, cv::Scalar(128, 128, 128)));
      probe.Close();
      return "";
    } catch (const InputError& e) {
      return std::string("libjpeg frames in libavformat's AVI muxer: ") + e.what();
    }
  }
  const char* fourccs[] = {"avc1", "H264", "X264"};
  for (const char* f : fourccs) {
    if (writer.open(path, cv::CAP_FFMPEG, cv::VideoWriter::fourcc(f[0], f[1], f[2], f[3]), fps,
                    size))
      return "";
  }
  return "FFmpeg backend with fourcc avc1, H264 and X264 (no H.264 encoder in this "
         "OpenCV/FFmpeg build?); use --codec mjpg";
}

}  // namespace

std::string VideoOptions::Validate() const {
  // Valid ranges (README "Valid ranges"); NaN fails every comparison.
  if (!(frame_rate_hz >= 0.1 && frame_rate_hz <= 1000))
    return fmt::format("frame_rate_hz = {} must be in [0.1, 1000] Hz", frame_rate_hz);
  if (!(duration_s <= kMaxVideoDurationS) || !std::isfinite(duration_s))
    return fmt::format(
        "duration_s = {} must be finite and at most {} s (<= 0: to the end of the "
        "track)",
        duration_s, kMaxVideoDurationS);
  if (!(std::abs(clock_offset_s) <= 86400))
    return fmt::format("clock_offset_s = {} must be within ±86400 s (a day)", clock_offset_s);
  if (codec != "mjpg" && codec != "h264")
    return fmt::format("codec '{}' is not mjpg or h264", codec);
  if (jpeg_quality < 1 || jpeg_quality > 100) return "jpeg_quality must be in 1..100";
  return render.Validate();
}

std::string CodecUnavailableReason(const std::string& codec) {
  if (codec != "mjpg" && codec != "h264")
    return fmt::format("codec '{}' is not mjpg or h264", codec);
  const auto path =
      std::filesystem::temp_directory_path() /
      fmt::format("deptrack_codec_probe_{}.{}", ::getpid(), codec == "mjpg" ? "avi" : "mp4");
  cv::VideoWriter writer;
  std::string reason = OpenWriter(writer, path.string(), codec, 15.0, {64, 48}, 90);
  if (reason.empty()) {
    writer.write(cv::Mat(48, 64, CV_8UC3, cv::Scalar(128, 128, 128)));
    writer.release();
  } else {
    reason = "could not open a writer: tried " + reason;
  }
  std::error_code ec;
  std::filesystem::remove(path, ec);
  return reason;
}

RenderedVideo RenderVideo(const camera::Camera& camera, camera::ImageSize size,
                          const std::vector<StateEnu>& states, const AircraftType& aircraft,
                          const VideoOptions& o, const std::string& video_path) {
  if (const auto msg = o.Validate(); !msg.empty()) throw ConfigError("video: " + msg);
  if (states.empty()) throw ConfigError("video: the track to render is empty");
  const std::string ext = o.codec == "mjpg" ? ".avi" : ".mp4";
  if (!EndsWith(video_path, ext)) {
    throw ConfigError(fmt::format("{}: codec {} writes {} files; name the video *{}", video_path,
                                  o.codec, o.codec == "mjpg" ? "AVI" : "MP4", ext));
  }
  const TimeNs first = o.first_frame_t != 0 ? o.first_frame_t : states.front().t;
  const TimeNs end = o.duration_s > 0 ? first + FromSeconds(o.duration_s) : states.back().t + 1;
  // Bounded before anything is rendered: a track of days at 1000 Hz is
  // refused rather than rendered for a week.
  const double seconds = ToSeconds(std::min(end, states.back().t + 1) - first);
  if (seconds * o.frame_rate_hz > kMaxVideoFrames) {
    throw ConfigError(fmt::format(
        "{}: {:.0f} s at {} Hz would be {:.0f} frames; at most {} are "
        "rendered (shorten the track or duration_s)",
        video_path, seconds, o.frame_rate_hz, seconds * o.frame_rate_hz, kMaxVideoFrames));
  }
  const SceneRenderer renderer(camera, size, o.render);
  // The encoder writes a temporary file beside the video, moved into place
  // when complete, so an interrupted run never leaves a cut-off video.
  files::AtomicFile video_file(video_path);
  const cv::Size frame_size{size.width, size.height};
  std::optional<video::MjpegAviWriter> mjpeg;
  cv::VideoWriter writer;
  if (o.codec == "mjpg") {
    mjpeg.emplace(video_file.temp_path(), frame_size, o.frame_rate_hz, o.jpeg_quality);
  } else if (const auto tried = OpenWriter(writer, video_file.temp_path(), o.codec, o.frame_rate_hz,
                                           frame_size, o.jpeg_quality);
             !tried.empty()) {
    throw InputError(fmt::format("{}: cannot open a video writer for codec {} (tried {})",
                                 video_path, o.codec, tried));
  }
  // The nose direction while standing still: that of the first motion.
  Eigen::Vector3d hint = Eigen::Vector3d::UnitY();
  for (const auto& s : states) {
    if (s.v_enu_mps.norm() > 1.0) {
      hint = s.v_enu_mps;
      break;
    }
  }
  RenderedVideo out;
  out.video_path = video_path;
  out.stamps_path = video::StampsPathFor(video_path);
  const TimeNs offset = FromSeconds(o.clock_offset_s);
  std::mt19937_64 rng(o.seed);
  SceneState scene;
  scene.aircraft = aircraft;
  double render_s = 0.0;
  const auto start_all = std::chrono::steady_clock::now();
  for (std::int64_t k = 0;; ++k) {
    // From the frame index, not by accumulation, so stamps do not drift.
    const TimeNs t = first + FromSeconds(static_cast<double>(k) / o.frame_rate_hz);
    if (t >= end || t > states.back().t) break;
    scene.t = t;
    scene.video_time_s = ToSeconds(t - first);
    scene.pose = std::nullopt;
    if (t >= states.front().t) {
      const StateEnu s = InterpolateState(states, t);
      scene.pose = AircraftPose{s.p_enu_m, s.v_enu_mps, hint};
    }
    const auto start = std::chrono::steady_clock::now();
    RenderedFrame f = renderer.Render(scene, rng);
    render_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (mjpeg)
      mjpeg->Write(f.image);
    else
      writer.write(f.image);
    video::FrameStamp stamp;
    stamp.frame = k;
    stamp.utc = t - offset;
    stamp.truth = video::StampTruth{f.truth.visible, f.truth.centroid_px.x(),
                                    f.truth.centroid_px.y(), f.truth.area_px, f.truth.whole};
    out.frames.push_back(stamp);
    out.truth.push_back(f.truth);
  }
  if (mjpeg)
    mjpeg->Close();
  else
    writer.release();
  if (out.frames.empty()) throw ConfigError("video: no frame lies within the track");
  video_file.Commit();
  video::WriteFrameStamps(out.stamps_path, out.frames, TimeBase::kUnixEpoch);
  const double n = static_cast<double>(out.frames.size());
  out.render_ms_per_frame = 1e3 * render_s / n;
  out.total_ms_per_frame =
      1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - start_all).count() / n;
  return out;
}

}  // namespace deptrack::sim
