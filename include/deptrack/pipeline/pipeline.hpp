#pragma once
// The tracking pipeline, shaped as the live service runs it, for as long as
// it runs:
//
//   source thread (per camera) ──frames──▶ tracker thread (per camera)
//        ──2-D observations──▶ fusion thread (merges the cameras in time
//        order, runs the stereo filter, cuts the stream into departures)
//        ──observations, 3-D states, departures──▶ writer thread (the Sink).
//
// Every arrow is a BoundedQueue (queue.hpp) with its own overflow policy and
// counters. Each stage owns its thread and ends when its input queue is
// closed and drained; only a source has no queue before it, and
// RequestStop() interrupts it (FrameSource::Interrupt). A broken input (a
// corrupt video) ends that camera's stream with the error recorded, and
// everything already tracked is still delivered. Replay runs file sources
// with kBlock (never drop); the service runs live sources with kDropOldest.
//
// Faults stay small. A frame the tracker cannot take (another size or type
// than the camera's, an index or stamp not after the previous frame's) is
// skipped and counted (CameraReport::bad_frames). An exception inside a
// tracker resets that camera's tracks (a fresh tracker; its track ids go on
// counting up) and is counted (tracker_resets); the camera goes on. An
// exception inside the fusion closes the departure in progress, written
// with what it had and marked DepartureEnd::kFusionFault, and the fusion
// goes on with a fresh filter for the next (PipelineResult::fusion_faults).
// A stage busy on one item for longer than PipelineOptions::stuck_after_s
// is stuck (Progress::stuck_stages): the service then stops feeding the
// systemd watchdog.
//
// Departures. A departure opens with the first 3-D state of the pair the
// hypothesis selector takes for a departing aircraft and ends when no new
// state has come for DepartureOptions::end_after_s of stream time (both
// cameras' tracks of it have ended), when it has lasted max_length_s (closed
// and marked), or at the end of the stream. It is then smoothed (RTS) and
// handed to the sink whole (DepartureSession): its 2-D observations from
// preroll_s before its first state, its filtered and smoothed states. The
// filter and the selector start afresh for the next one, so what the fusion
// stage holds is bounded by one departure however long the pipeline runs.
// While no camera detects anything, each tracker stage sends the fusion its
// watermark (MultiTracker::watermark) every tick_s of frame time, so the
// stream time moves on and a departure ends without waiting for the next
// detection.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "deptrack/camera/camera.hpp"
#include "deptrack/fusion/association.hpp"
#include "deptrack/fusion/filter.hpp"
#include "deptrack/io/tracks.hpp"
#include "deptrack/pipeline/queue.hpp"
#include "deptrack/track/tracker.hpp"
#include "deptrack/video/source.hpp"

namespace deptrack::pipeline {

// Which of one camera's detections keep their track's time order: a
// difference blob is stamped at the middle of its frame pair and a
// silhouette at its frame, so one track's stamps can repeat or step back
// when the tracker changes path or gap. The fusion needs each track's
// stamps increasing; a detection that is not after its track's previous
// accepted one is left out. Memory stays bounded: tracks silent for
// forget_after are forgotten (ids only count up).
class TrackOrder {
 public:
  explicit TrackOrder(TimeNs forget_after = 60 * kNsPerSecond) : forget_after_(forget_after) {}
  // True when t is after track's previous accepted stamp (or the first).
  bool Accept(int track, TimeNs t);
  std::size_t tracks() const { return last_.size(); }

 private:
  TimeNs forget_after_;
  std::map<int, TimeNs> last_;
};

struct CameraStream {
  std::string name;                            // "master", "remote", ...
  std::unique_ptr<video::FrameSource> source;  // owned by the pipeline
  const camera::Camera* camera = nullptr;      // not owned; outlives the pipeline
  double clock_offset_s = 0.0;                 // stamp + offset = GPS time
  track::TrackerOptions tracker;
};

// Why a departure was closed.
enum class DepartureEnd {
  kTracksEnded,  // no new 3-D state for end_after_s
  kTooLong,      // it lasted max_length_s: closed and marked
  kStreamEnded,  // the input ended (end of the videos, or a stop)
  kFusionFault,  // the fusion failed on it: written with what it had (DepartureSession::fault)
  kRecovered,    // written after a crash from its journal (journal.hpp): not smoothed
};
// "tracks-ended", "too-long", "stream-ended", "fusion-fault", "recovered"
std::string_view ToString(DepartureEnd e);

struct DepartureOptions {
  // Stream time without a new 3-D state after which a departure has ended,
  // seconds. Longer than the filter's coasting (FilterOptions::max_coast_s),
  // so that a short loss of the aircraft does not split its departure.
  double end_after_s = 10.0;
  // A departure still open after this long (from its first state) is closed
  // and marked kTooLong, seconds.
  double max_length_s = 600.0;
  // 2-D observations kept with a departure from before its first 3-D state
  // (the tracks' confirmation and the selector's evidence), seconds.
  double preroll_s = 5.0;
  // Frame time between the watermarks a camera that releases nothing sends
  // to the fusion stage, seconds.
  double tick_s = 0.5;
  std::string Validate() const;  // empty when valid, else names the field
};

// One departure as the fusion stage hands it over.
struct DepartureSession {
  int number = 0;            // 1, 2, ... in this pipeline's run
  TimeNs first_state_t = 0;  // GPS time of its first and last 3-D state
  TimeNs last_state_t = 0;
  DepartureEnd end = DepartureEnd::kStreamEnded;
  // Per camera (the pipeline's order, camera names and stamps): every
  // observation from preroll_s before the first state to the close, of all
  // the camera's hypotheses (Observation2d::fused tells the departure's).
  std::vector<io::Track2d> tracks;
  std::vector<fusion::FusedState> filtered, smoothed;  // segments from 0
  fusion::FilterStats fusion_stats;
  fusion::AssociationStats association_stats;
  std::string smoother_error;  // empty unless smoothing failed (filtered kept)
  std::string fault;           // kFusionFault: the fusion's error
};

// Test seams: called on the stage's thread before each tracked frame and
// each fused detection; what they throw is what a fault in that stage
// throws (the pipeline's fault isolation is tested with them).
struct FaultInjection {
  virtual ~FaultInjection() = default;
  virtual void BeforeTrack(int /*camera*/, std::int64_t /*frame*/) {}
  virtual void BeforeFuse(int /*camera*/, TimeNs /*t*/) {}
};

// The writer stage: called on the writer thread only, in the order the
// fusion stage produced things: time order across cameras, except a live
// camera's late observations (PipelineOptions::max_merge_wait), which come
// when they arrive (each camera's own observations are always in order). A
// departure comes after the observations and states it contains. An
// exception thrown by a sink is caught, counted and logged
// (PipelineResult::sink_errors); the pipeline goes on.
class Sink {
 public:
  virtual ~Sink() = default;
  virtual void OnObservation(int camera, const io::Observation2d& obs) = 0;
  virtual void OnState(const fusion::FusedState& state) = 0;
  // The fusion opened departure `number` with its first 3-D state at t (GPS
  // time): before that state. A departure opened may be dropped (all its
  // states were of an aircraft's part), and the next one opens with the same
  // number; it is OnDeparture that says one was recorded.
  virtual void OnDepartureStart(int /*number*/, TimeNs /*t*/) {}
  virtual void OnDeparture(const DepartureSession& departure) = 0;
};

struct PipelineOptions {
  OverflowPolicy frame_policy = OverflowPolicy::kBlock;
  std::size_t frame_queue_capacity = 16;          // frames per camera
  std::size_t observation_queue_capacity = 4096;  // 2-D observations per camera
  std::size_t output_queue_capacity = 4096;       // items to the writer
  // Pace each source to its stamps (as a live camera delivers), instead of
  // as fast as the machine allows.
  bool realtime = false;
  // The fusion stage waits at most this long for a camera that has nothing
  // queued before it goes on without it (a dead live camera must not stall
  // the track) and polls it until it delivers again (merge.hpp); an
  // observation older than what was already fused is then written but not
  // fused, and counted. Zero waits forever (replay: strict time order).
  std::chrono::milliseconds max_merge_wait{0};
  // Live cameras: a camera that has delivered no frame for
  // departure.end_after_s releases what its tracker holds and its stream
  // time goes on with the monotonic clock (watermarks from its last frame's
  // stamp plus the time since it arrived), so a departure in progress is
  // closed and written when every camera has gone quiet, not only when one
  // comes back. Off in replay, where time is the files' alone.
  bool live = false;
  // Floor of the σ of a detected centroid given to fusion, pixels: the
  // tracker's measured σ (Observation2d::sigma_px) is used where larger. The
  // floor also covers what the motion model does not (a departure's
  // acceleration between frames), which a measured σ of a few hundredths of
  // a pixel would not.
  double pixel_sigma_px = 0.5;
  fusion::FilterOptions fusion;
  // Which of each camera's tracks (Observation2d::track) is the departure:
  // only those hypotheses' detections reach the filter.
  fusion::AssociationOptions association;
  DepartureOptions departure;
  // Keep the whole run's 2-D tracks and 3-D states for PipelineResult
  // (replay). The service turns it off: the departures go to the sink, and
  // nothing grows with the time the pipeline runs.
  bool keep_run_history = true;
  // A stage busy on one frame, detection or departure for longer than this
  // is stuck (Progress::stuck_stages), seconds.
  double stuck_after_s = 30.0;
  std::shared_ptr<FaultInjection> faults;  // tests only; null: none
  std::string Validate() const;            // empty when valid, else names the field
};

struct CameraReport {
  std::string name;
  std::int64_t frames_read = 0;
  std::int64_t expected_frames = -1;
  QueueCounters frame_queue;
  QueueCounters observation_queue;
  track::TrackerStats tracker;
  // Observations older than what the merge had released when this camera
  // came back after being given up on (live only): written to its 2-D
  // track, not fused.
  std::int64_t late_observations = 0;
  // Detections not after their track's previous one (a difference blob is
  // stamped at the middle of its frame pair, a silhouette at its frame):
  // not offered to the fusion, which needs each track's stamps increasing.
  std::int64_t unordered_in_track = 0;
  double source_busy_s = 0.0;  // decode + plane extraction
  double tracker_busy_s = 0.0;
  // Frames skipped: another size or type than the camera's, or an index or
  // stamp not after the previous frame's.
  std::int64_t bad_frames = 0;
  std::int64_t tracker_resets = 0;  // tracker exceptions: its tracks were reset
  std::string last_fault;           // the last bad frame's or tracker exception's message
  std::string error;                // empty, or why this camera's stream ended early
};

struct PipelineResult {
  // With keep_run_history (else empty): per camera, camera stamps, as
  // tracked; and every departure's states one after the other, their
  // segments numbered on through the run.
  std::vector<io::Track2d> tracks;
  std::vector<fusion::FusedState> filtered;
  std::vector<fusion::FusedState> smoothed;
  int departures = 0;                          // handed to the sink
  fusion::FilterStats fusion_stats;            // summed over the departures' filters
  fusion::AssociationStats association_stats;  // likewise
  std::int64_t sink_errors = 0;                // sink calls that threw
  std::string first_sink_error;
  std::vector<CameraReport> cameras;
  QueueCounters output_queue;
  double fusion_busy_s = 0.0;
  double wall_s = 0.0;
  std::int64_t fusion_faults = 0;  // fusion exceptions (each closed its departure)
  std::string fusion_error;        // the first fusion exception, or the smoother's
  bool ok() const;                 // no camera and no fusion error
};

// Frames read so far, per camera: for progress bars.
struct Progress {
  std::vector<std::int64_t> frames_read;
  std::vector<std::int64_t> expected_frames;
  std::vector<std::int64_t> frames_dropped;  // by the frame queue (live: a slow tracker)
  std::vector<std::int64_t> bad_frames;      // CameraReport::bad_frames so far
  std::vector<std::int64_t> tracker_resets;  // CameraReport::tracker_resets so far
  std::int64_t fusion_faults = 0;
  std::string last_fault;  // the last fault in any stage ("" none)
  // Stages busy on one item for longer than PipelineOptions::stuck_after_s.
  int stuck_stages = 0;
  // From a frame's arrival to the 3-D state it made leaving the fusion
  // stage, over the last (at most 4096) states, ms; NaN before the first.
  double latency_p50_ms = std::numeric_limits<double>::quiet_NaN();
  double latency_p99_ms = std::numeric_limits<double>::quiet_NaN();
  std::int64_t latency_samples = 0;  // states measured since the start
  int stages_running = 0;            // stage threads not yet ended (of stages_total)
  int stages_total = 0;
  std::int64_t states = 0;
  int departures = 0;
  bool done = false;
};

class Pipeline {
 public:
  // Throws ConfigError on invalid options, a stream without a source or a
  // camera, or tracker options the tracker refuses.
  Pipeline(std::vector<CameraStream> streams, const PipelineOptions& options, Sink* sink);
  ~Pipeline();  // stops and joins if still running
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  void Start();
  // Interrupts the sources; the stages then drain, the departure in
  // progress is closed (kStreamEnded) and handed to the sink, and they end.
  void RequestStop();
  // Joins every stage and returns the result (smoothing done). Call once.
  PipelineResult Wait();
  Progress progress() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Start + Wait.
PipelineResult RunPipeline(std::vector<CameraStream> streams, const PipelineOptions& options,
                           Sink* sink);

}  // namespace deptrack::pipeline
