#include "deptrack/pipeline/replay.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <thread>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/fusion/output.hpp"

namespace deptrack::pipeline {

ReplayResult RunReplay(const std::vector<camera::CameraCalibration>& calibrations,
                       const site::Site& site, const ReplayOptions& options,
                       const std::function<void(const Progress&)>& on_progress) {
  if (options.videos.size() < 2)
    throw ConfigError("replay needs the videos of at least two cameras");
  std::map<std::string, const camera::CameraCalibration*> by_name;
  for (const auto& c : calibrations) by_name[c.name] = &c;
  const triangulate::JobOptions raw_options = RawTriangulationOptions(options.computation);
  std::set<std::string> seen;
  std::vector<std::unique_ptr<video::FrameSource>> sources;
  std::vector<camera::CameraCalibration> used;
  std::vector<std::string> used_files;  // where each came from, when known
  for (const auto& v : options.videos) {
    const auto it = by_name.find(v.camera);
    if (it == by_name.end())
      throw ConfigError(
          fmt::format("video {} is for camera '{}', which has no calibration", v.path, v.camera));
    if (!seen.insert(v.camera).second)
      throw ConfigError(fmt::format("camera '{}' has two videos", v.camera));
    const auto& cal = *it->second;
    if (const double d = triangulate::OriginMismatchM(cal, site);
        d > raw_options.max_origin_mismatch_m)
      throw ConfigError(fmt::format(
          "calibration of '{}' is in an ENU frame {:.3f} m from the site's origin", cal.name, d));
    auto source = video::OpenVideoFile(v.path, {options.computation.plane, v.stamps});
    const auto size = source->size();
    if (size.width != cal.image.width || size.height != cal.image.height)
      throw InputError(fmt::format("{}: frames are {}x{} but camera '{}' is calibrated for {}x{}",
                                   v.path, size.width, size.height, cal.name, cal.image.width,
                                   cal.image.height));
    sources.push_back(std::move(source));
    used.push_back(cal);
    const auto index = static_cast<std::size_t>(&cal - calibrations.data());
    used_files.push_back(index < options.calibration_files.size() ? options.calibration_files[index]
                                                                  : std::string());
  }
  PipelineSetup setup =
      SetUpPipeline(options.computation, used, site, std::move(sources), Flow::kReplay);
  setup.options.realtime = options.realtime;
  for (const auto& w : setup.warnings) spdlog::warn("{}", w);

  ReplayResult r;
  std::unique_ptr<DepartureRecorder> recorder;
  if (!options.out_dir.empty()) {
    DepartureRecordOptions ro;
    ro.root = options.out_dir + "/departures";
    ro.site = &site;
    ro.site_file = site.source;
    ro.calibrations = used;
    ro.calibration_files = used_files;
    ro.triangulation = raw_options;
    ro.configuration = ComputationToml(options.computation);
    recorder = std::make_unique<DepartureRecorder>(std::move(ro));
  }
  {
    Pipeline p(std::move(setup.streams), setup.options, recorder.get());
    p.Start();
    if (on_progress) {
      // The pipeline's threads do the work; this one only reports.
      std::thread reporter([&] {
        for (;;) {
          const auto pr = p.progress();
          on_progress(pr);
          if (pr.done) break;
          std::this_thread::sleep_for(std::chrono::milliseconds(200));
        }
      });
      r.pipeline = p.Wait();
      reporter.join();
    } else {
      r.pipeline = p.Wait();
    }
  }
  if (recorder) r.departure_folders = recorder->folders();

  r.raw = RawPoints(used, r.pipeline.tracks, site, raw_options);
  if (!options.out_dir.empty()) {
    for (const auto& name : WriteTrackProducts(
             [&](std::string_view n) { return options.out_dir + "/" + std::string(n); },
             r.pipeline.tracks, r.raw, r.pipeline.filtered, r.pipeline.smoothed, site))
      r.files.push_back(options.out_dir + "/" + name);
  }
  r.summary = FormatReplaySummary(r);
  if (!options.out_dir.empty()) {
    const std::string path = options.out_dir + "/summary.txt";
    files::WriteFileAtomically(path, r.summary);
    r.files.push_back(path);
  }
  return r;
}

std::vector<std::string> ReplayOutputFiles(const std::string& out_dir,
                                           const ReplayOptions& options) {
  std::vector<std::string> cameras;
  for (const auto& v : options.videos) cameras.push_back(v.camera);
  std::vector<std::string> out;
  for (const auto& name : TrackProductNames(cameras)) out.push_back(out_dir + "/" + name);
  out.push_back(out_dir + "/summary.txt");
  return out;
}

std::string FormatReplaySummary(const ReplayResult& r) {
  const auto& p = r.pipeline;
  std::string s;
  s += "camera   frames   expected  detected  coasting  dropped  tracks  decode_s  track_s  "
       "status\n";
  for (size_t i = 0; i < p.cameras.size(); ++i) {
    const auto& c = p.cameras[i];
    std::int64_t det = 0, coast = 0;
    for (const auto& o : p.tracks[i].obs) {
      det += o.state == io::DetectionState::kDetected;
      coast += o.state == io::DetectionState::kCoasting;
    }
    s += fmt::format("{:<8} {:>6} {:>10} {:>9} {:>9} {:>8} {:>7} {:>9.2f} {:>8.2f}  {}\n", c.name,
                     c.frames_read, c.expected_frames, det, coast, c.frame_queue.dropped,
                     c.tracker.tracks_started, c.source_busy_s, c.tracker_busy_s,
                     c.error.empty() ? "ok" : c.error);
  }
  const auto& f = p.fusion_stats;
  s += fmt::format(
      "fusion: {} measurements, {} accepted, {} gated, {} resets ({} to a track both cameras "
      "support; {} such candidates unconfirmed), {} segments; {} filtered, {} smoothed states; "
      "busy {:.2f} s{}\n",
      f.measurements, f.accepted, f.gated, f.resets, f.one_camera_restarts, f.candidates_dropped,
      f.segments, p.filtered.size(), p.smoothed.size(), p.fusion_busy_s,
      p.fusion_error.empty() ? "" : "; ERROR " + p.fusion_error);
  const auto& a = p.association_stats;
  std::int64_t unordered = 0;
  for (const auto& c : p.cameras) unordered += c.unordered_in_track;
  s += fmt::format(
      "association: {} detections offered, {} taken as the departure's, {} of other objects "
      "held back; {} selections ({} replacing a wrong one, {} a part of the aircraft by the "
      "whole: {} states of the part dropped); {} detections out of time order in their track "
      "left out\n",
      a.offered, a.passed, a.held, a.selections, a.switches, a.wholes, f.discarded, unordered);
  s += fmt::format("departures: {}{}{}\n", p.departures,
                   r.departure_folders.empty() ? "" : ", each in a folder under departures/",
                   p.sink_errors > 0
                       ? fmt::format("; {} NOT RECORDED: {}", p.sink_errors, p.first_sink_error)
                       : "");
  s += fmt::format("raw triangulation: {} rows, {} points, {} monocular, {} inconsistent\n",
                   r.raw.summary.rows, r.raw.summary.points, r.raw.summary.monocular,
                   r.raw.summary.inconsistent);
  // The size the centroid-offset σ are fractions of (per smoothed segment).
  std::string sizes;
  int last_segment = -1;
  for (const fusion::FusedState& st : p.smoothed) {
    if (st.segment == last_segment) continue;
    last_segment = st.segment;
    sizes += fmt::format("{}{}", sizes.empty() ? "" : ", ",
                         st.size_m > 0 ? fmt::format("{:.1f} m", st.size_m) : "not measured");
  }
  s += fmt::format(
      "aircraft size from the detections' boxes: {} (raw points), {} (per smoothed "
      "segment)\n",
      r.raw.measured_size_m > 0 ? fmt::format("{:.1f} m", r.raw.measured_size_m) : "not measured",
      sizes.empty() ? "none" : sizes);
  std::int64_t frames = 0;
  for (const auto& c : p.cameras) frames += c.frames_read;
  s += fmt::format("wall {:.2f} s, {:.0f} frames/s over all cameras\n", p.wall_s,
                   p.wall_s > 0 ? frames / p.wall_s : 0.0);
  return s;
}

}  // namespace deptrack::pipeline
