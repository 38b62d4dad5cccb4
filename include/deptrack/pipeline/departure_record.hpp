#pragma once
// Where tracking products go on disk, for a whole replay and for each
// departure: the 2-D tracks, the raw per-frame triangulation of their
// detections, the filtered and the smoothed 3-D track. A departure is one
// folder, written atomically (files::AtomicDirectory), with a metadata file
// (departure.json) that says what it is and what made it, and the
// computation it was recorded with (configuration.toml, computation.hpp).
//
// departure.json (format "deptrack-departure/1"):
//   number, first_state_utc, last_state_utc, duration_s, end
//   ("tracks-ended", "too-long", "stream-ended", "fusion-fault",
//   "recovered"), complete (true only for "tracks-ended"), software
//   {name, version}, written_utc, site {name, file, sha256},
//   calibrations [{camera, file, sha256, clock_offset_s}], cameras [{name,
//   observations, detections, coasting, fused}], fusion {...FilterStats},
//   association {...AssociationStats}, states {filtered, smoothed}, fault,
//   smoother_error, raw_points {rows, points}, synchronisation
//   (CheckSynchronisation), camera_health (what the
//   options' camera_health gave, or null), side_camera (null without one,
//   else {name, trigger_utc, wanted, complete, error, frames [{file, index,
//   utc}]}: the side camera's burst, side_NN.jpg), configuration (file name
//   or null), files [{name, bytes, sha256}] (every other file of the
//   folder, site.toml among them: the site's effective values).

#include <chrono>
#include <deque>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "deptrack/camera/calibration_file.hpp"
#include "deptrack/pipeline/journal.hpp"
#include "deptrack/pipeline/pipeline.hpp"
#include "deptrack/pipeline/side_camera.hpp"
#include "deptrack/site/site.hpp"
#include "deptrack/triangulate/job.hpp"
#include "deptrack/triangulate/sync.hpp"

namespace deptrack::pipeline {

// The detections of a 2-D track only: coasting rows are the tracker's
// predictions, not measurements, and must not be triangulated.
io::Track2d Detections(const io::Track2d& track);

// The raw per-frame triangulation of the tracks' detections (empty when a
// camera has none). `calibrations` in the tracks' order.
triangulate::JobResult RawPoints(const std::vector<camera::CameraCalibration>& calibrations,
                                 const std::vector<io::Track2d>& tracks, const site::Site& site,
                                 const triangulate::JobOptions& options);

// Writes <camera>_track2d.csv per track, points.csv, filtered.csv and
// (with write_smoothed) smoothed.csv to file(name); returns the names
// written, in that order.
// The time base is the first track's. Throws InputError when a file cannot
// be written.
std::vector<std::string> WriteTrackProducts(
    const std::function<std::string(std::string_view)>& file,
    const std::vector<io::Track2d>& tracks, const triangulate::JobResult& raw,
    const std::vector<fusion::FusedState>& filtered,
    const std::vector<fusion::FusedState>& smoothed, const site::Site& site,
    bool write_smoothed = true);

// The file names WriteTrackProducts writes for these cameras.
std::vector<std::string> TrackProductNames(const std::vector<std::string>& cameras);

struct DepartureRecordOptions {
  std::string root;  // departures go to root/<name>/
  const site::Site* site = nullptr;
  std::string site_file;  // where the site was read from (hashed), or empty
  // The pipeline's cameras, in its order, and the files they came from
  // (hashed; empty entries are recorded as unknown).
  std::vector<camera::CameraCalibration> calibrations;
  std::vector<std::string> calibration_files;
  triangulate::JobOptions triangulation;
  std::string configuration;  // the configuration used (TOML), stored as configuration.toml
  // The cameras' health over the departure (the live service's link
  // counters), called on the writer thread as each departure is written.
  std::function<nlohmann::ordered_json(const DepartureSession&)> camera_health;
  // The side camera (not owned), triggered at each departure's start; its
  // burst is saved with the departure. Null: none.
  SideCamera* side_camera = nullptr;
  // How long the writer waits for a burst still filling (a departure that
  // ended within a second of its start, or a stop) before saving what came.
  std::chrono::milliseconds side_wait{2000};
  // The synchronisation check (CheckSynchronisation) and who hears its
  // result (the service's status; writer thread). Null: nobody.
  triangulate::SyncOptions sync;
  std::function<void(const nlohmann::ordered_json&)> sync_report;
  // Journal the departure in progress (journal.hpp) as
  // root/.open-departure.journal, and write the one a crash left at the
  // start. Its preroll: observations from this long before a departure's
  // first state (DepartureOptions::preroll_s), seconds.
  bool journal = false;
  double preroll_s = 5.0;
};

// How far each camera's stamps are out of step with the first camera's,
// from the departure's fused detections (triangulate/sync.hpp): per camera
// {camera, against, estimated, offset_s, sigma_s, trusted,
// beyond_frame_period, pairs, chi2_per_pair, chi2_per_pair_as_stamped,
// note}; a trusted offset beyond the camera's frame period is logged as a
// warning. departure.json's "synchronisation".
nlohmann::ordered_json CheckSynchronisation(const DepartureSession& d,
                                            const DepartureRecordOptions& options);

// "20130726T112913.200Z-001" for departure 1 whose first state is at
// 2013-07-26T11:29:13.2Z ("T112913.200-001" on a time-of-day base).
std::string DepartureFolderName(const DepartureSession& d, TimeBase base);

// Writes one departure under options.root, with the side camera's burst
// when one is given; returns its folder. A name already taken gets "-2",
// "-3", ... appended. Throws InputError (the partial folder is removed) when
// it cannot be written, ConfigError when the options lack the site or a
// camera's calibration.
std::string WriteDepartureFolder(const DepartureSession& d, const DepartureRecordOptions& options,
                                 const SideBurst* side = nullptr);

// The writer stage's sink that records every departure as a folder and
// hands each finished folder on (to the outbox; nothing by default).
class DepartureRecorder final : public Sink {
 public:
  using Handoff = std::function<void(const std::string& folder, const DepartureSession& d)>;
  // Removes the temporary folders of departures whose writing was cut off
  // (a kill or a power cut) from options.root. Throws ConfigError as
  // WriteDepartureFolder.
  explicit DepartureRecorder(DepartureRecordOptions options, Handoff handoff = {});
  void OnObservation(int camera, const io::Observation2d& obs) override;
  void OnState(const fusion::FusedState& state) override;
  void OnDepartureStart(int number, TimeNs t) override;
  void OnDeparture(const DepartureSession& d) override;
  const std::vector<std::string>& folders() const { return folders_; }
  int unfinished_removed() const { return unfinished_removed_; }
  // The folder of the departure a crash left in the journal, written at
  // construction (empty: there was none).
  const std::string& recovered() const { return recovered_; }
  static constexpr const char* kJournalName = ".open-departure.journal";

 private:
  void Recover();
  DepartureRecordOptions options_;
  Handoff handoff_;
  std::unique_ptr<DepartureJournal> journal_;
  std::vector<std::deque<io::Observation2d>> recent_;  // per camera, for the journal's preroll
  std::string recovered_;
  std::vector<std::string> folders_;
  int unfinished_removed_ = 0;
};

}  // namespace deptrack::pipeline
