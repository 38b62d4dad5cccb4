#pragma once
// What the pipeline computes from the cameras' pictures, as one options
// set, read one way and wired one way for `deptrack replay` and for the
// service (`deptrack run`): the same pictures give the same 3-D states
// with the same σ whichever of the two runs them.
//
// The tables (TOML), each optional, every key optional with the defaults
// below; the service configuration holds them beside its own tables, and
// every departure folder keeps them in effect as configuration.toml, which
// `deptrack replay --config` reads back:
//
//   [pipeline]      plane, runway_start_region, pixel_sigma_px, and how
//                   frames flow live: frame_queue_capacity, max_merge_wait_ms
//   [tracker]       the per-camera tracker (config/tracker.toml's keys)
//   [association]   which of each camera's tracks is the departure
//   [fusion]        the stereo Kalman filter
//   [triangulation] apply_clock_offsets, max_origin_mismatch_m, and the raw
//                   per-frame points' method
//   [departure]     end_after_s, max_length_s, preroll_s, tick_s
//   [sigma]         aircraft_type, systematic: what every σ includes
//
// The flow (replay reads files as fast as it may and never drops a frame;
// live drops the oldest frame when its tracker is behind and waits at most
// max_merge_wait_ms for a silent camera) is the only difference between the
// two, and it changes no figure where no frame is dropped.

#include <toml++/toml.h>

#include <chrono>
#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "deptrack/camera/calibration_file.hpp"
#include "deptrack/pipeline/pipeline.hpp"
#include "deptrack/site/site.hpp"
#include "deptrack/triangulate/job.hpp"
#include "deptrack/video/source.hpp"

namespace deptrack::pipeline {

// What every 3-D state's σ includes ([sigma]).
struct SigmaModel {
  // "unknown", or a type the centroid model knows (seneca, 737, 747): the
  // states are then moved onto the aircraft's reference point and only the
  // model's residual is bounded; unknown bounds the offset of the
  // silhouette centroid by fractions of the measured size.
  std::string aircraft_type = "unknown";
  // The errors every frame shares: the calibrations' covariance, the clock
  // offsets' σ and the centroid offset (triangulate/systematic.hpp). Off:
  // the pixel noise alone.
  bool systematic = true;
};

struct Computation {
  video::Plane plane = video::Plane::kGreen;
  // Start each camera's track search on the image of the runway corridor
  // (track/start_region.hpp) instead of the tracker's configured region.
  bool runway_start_region = true;
  // Floor of the centroid σ given to the fusion and the raw points, px.
  double pixel_sigma_px = 0.5;
  track::TrackerOptions tracker;
  fusion::AssociationOptions association;
  // Its systematic and centroid_model are made by SetUpPipeline from the
  // calibrations and `sigma`.
  fusion::FilterOptions fusion;
  // The raw per-frame points (replay's points.csv and each departure's):
  // method, apply_clock_offsets (the calibrations' offsets, stamp + offset =
  // GPS; they hold for the fusion too) and max_origin_mismatch_m are read;
  // pixel σ, systematic σ and centroid offset follow the fields above.
  triangulate::JobOptions triangulation;
  DepartureOptions departure;
  SigmaModel sigma;
  // How frames flow live; replay takes frame_queue_capacity only.
  std::size_t frame_queue_capacity = 16;
  std::chrono::milliseconds max_merge_wait{200};
};

// Every key's value in effect, as TOML (the computation's tables only):
// what a departure folder keeps as configuration.toml, and reads back as
// the same computation. ConfigError when a value is out of its range.
std::string ComputationToml(const Computation& c);

// The tables above, for a reader of a file that holds them beside its own.
const std::vector<std::string>& ComputationTables();

// Reads the computation's tables of `doc` (absent tables and keys keep
// their defaults) and, with `echo`, inserts each table's values in effect
// into it. ConfigError "file:line:column: [table]: message" naming the key
// for an unknown key, a wrong type or a value out of range; ConfigError
// for an unknown aircraft type.
Computation ReadComputation(const toml::table& doc, const std::string& file,
                            toml::table* echo = nullptr);

// A file holding a computation: a departure folder's configuration.toml,
// or a file that holds it beside tables of its own, `other_tables`, which
// are passed over (a service configuration: service::ServiceTables()); any
// other table is refused. `path` empty: the defaults. Each key of
// `overrides`' tables replaces the file's (a command line's options).
Computation LoadComputation(const std::string& path, const toml::table& overrides = {},
                            const std::vector<std::string>& other_tables = {});

// The raw triangulation options that go with the computation.
triangulate::JobOptions RawTriangulationOptions(const Computation& c);

enum class Flow {
  kReplay,  // files: never drop, strict time order, the run's history kept
  kLive,    // cameras: drop the oldest frame, wait at most max_merge_wait, nothing kept
};

// The pipeline for a computation and its cameras, as replay and the service
// both run it.
struct PipelineSetup {
  std::vector<std::unique_ptr<camera::Camera>> models;  // must outlive the pipeline
  std::vector<CameraStream> streams;
  PipelineOptions options;
  std::vector<std::string> warnings;  // e.g. a calibration without [covariance]
};

// sources[i] delivers calibrations[i]'s camera (sized as its calibration).
// Throws ConfigError when the counts differ or the computation's options
// are refused by a stage.
PipelineSetup SetUpPipeline(const Computation& c,
                            const std::vector<camera::CameraCalibration>& calibrations,
                            const site::Site& site,
                            std::vector<std::unique_ptr<video::FrameSource>> sources, Flow flow);

}  // namespace deptrack::pipeline
