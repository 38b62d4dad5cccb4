#pragma once
// An offline replay (`deptrack replay`): recorded videos of the site's
// cameras + their calibrations → the pipeline (pipeline.hpp, file sources,
// never dropping) → 2-D tracks, raw per-frame triangulation, the filtered
// and the RTS-smoothed 3-D track, and a summary. The command only parses
// options and prints; this is the logic, so tests run exactly what users run.

#include <functional>
#include <string>
#include <vector>

#include "deptrack/camera/calibration_file.hpp"
#include "deptrack/pipeline/computation.hpp"
#include "deptrack/pipeline/departure_record.hpp"
#include "deptrack/pipeline/pipeline.hpp"
#include "deptrack/site/site.hpp"
#include "deptrack/triangulate/job.hpp"
#include "deptrack/video/source.hpp"

namespace deptrack::pipeline {

struct ReplayVideo {
  std::string camera;  // calibration name ("master", "remote", "side")
  std::string path;    // the video file
  std::string stamps;  // empty: <path>.stamps.csv
};

struct ReplayOptions {
  std::vector<ReplayVideo> videos;
  // What is computed, exactly as the service computes it (computation.hpp).
  Computation computation;
  // Pace each video to its stamps (as a live camera delivers).
  bool realtime = false;
  std::string out_dir;  // empty: write nothing
  // The files the calibrations were read from, in RunReplay's order (for
  // the departures' metadata; may be empty).
  std::vector<std::string> calibration_files;
};

struct ReplayResult {
  PipelineResult pipeline;
  triangulate::JobResult raw;      // per-frame triangulation of the 2-D tracks
  std::vector<std::string> files;  // written
  // One folder per departure under out_dir/departures/ (departure_record.hpp).
  std::vector<std::string> departure_folders;
  std::string summary;  // human-readable, also written to summary.txt
};

// The files RunReplay writes into `out_dir` for the whole run:
// <camera>_track2d.csv per video, points.csv, filtered.csv, smoothed.csv and
// summary.txt. Each is written whole under a temporary name and renamed
// (core/files.hpp). Each departure is also written, as it ends, to a folder
// of its own under out_dir/departures/ (departure_record.hpp).
std::vector<std::string> ReplayOutputFiles(const std::string& out_dir,
                                           const ReplayOptions& options);

// Throws ConfigError for a video without a calibration of its name, the same
// camera twice, fewer than two cameras, or a calibration/site mismatch;
// InputError when a video cannot be opened or its frame size is not the
// calibration's image size. A stream that breaks while running (truncated or
// corrupt data) does not throw: its error is in pipeline.cameras[i].error,
// and everything tracked before it is kept and written.
ReplayResult RunReplay(const std::vector<camera::CameraCalibration>& calibrations,
                       const site::Site& site, const ReplayOptions& options,
                       const std::function<void(const Progress&)>& on_progress = {});

// The summary text: per camera frames, detections, coasting, drops, busy
// time; fusion counts; raw triangulation counts; wall time and frame rate.
std::string FormatReplaySummary(const ReplayResult& r);

}  // namespace deptrack::pipeline
