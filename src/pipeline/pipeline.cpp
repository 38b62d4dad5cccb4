#include "deptrack/pipeline/pipeline.hpp"

#include <fmt/format.h>
#include <pthread.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <mutex>
#include <tuple>
#include <variant>
#include <vector>

#include "deptrack/core/error.hpp"
#include "deptrack/pipeline/merge.hpp"

namespace deptrack::pipeline {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::int64_t MonotonicNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}

// The last kCapacity latencies (fusion thread writes, progress() reads).
class LatencyWindow {
 public:
  static constexpr std::size_t kCapacity = 4096;
  void Add(std::int64_t ns) {
    const std::lock_guard lock(m_);
    if (ring_.size() < kCapacity)
      ring_.push_back(ns);
    else
      ring_[static_cast<std::size_t>(count_ % static_cast<std::int64_t>(kCapacity))] = ns;
    ++count_;
  }
  // p50, p99 in ms and the number measured in all.
  std::tuple<double, double, std::int64_t> Quantiles() const {
    std::vector<std::int64_t> v;
    std::int64_t n = 0;
    {
      const std::lock_guard lock(m_);
      v = ring_;
      n = count_;
    }
    if (v.empty()) return {std::nan(""), std::nan(""), 0};
    const auto at = [&](double q) {
      const auto k = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5);
      std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
      return static_cast<double>(v[k]) / 1e6;
    };
    const double p50 = at(0.50);
    return {p50, at(0.99), n};
  }

 private:
  mutable std::mutex m_;
  std::vector<std::int64_t> ring_;
  std::int64_t count_ = 0;
};

// What the fusion stage hands the writer.
struct ObservationItem {
  int camera = 0;
  io::Observation2d obs;
};
struct DepartureStartItem {
  int number = 0;
  TimeNs t = 0;
};
using OutputItem = std::variant<ObservationItem, fusion::FusedState, DepartureStartItem,
                                std::shared_ptr<const DepartureSession>>;

// A tracker stage's watermark: no detection, only the stamp the camera's
// stream has reached.
bool IsTick(const io::Observation2d& o) { return o.state == io::DetectionState::kNone; }

void Add(fusion::FilterStats& sum, const fusion::FilterStats& s) {
  sum.measurements += s.measurements;
  sum.accepted += s.accepted;
  sum.gated += s.gated;
  sum.resets += s.resets;
  sum.segments += s.segments;
  sum.initialised_with += s.initialised_with;
  sum.one_camera_restarts += s.one_camera_restarts;
  sum.candidates_dropped += s.candidates_dropped;
  sum.discarded += s.discarded;
}

void Add(track::TrackerStats& sum, const track::TrackerStats& s) {
  sum.frames += s.frames;
  sum.detections += s.detections;
  sum.coasted += s.coasted;
  sum.tracks_started += s.tracks_started;
  sum.tracks_dropped += s.tracks_dropped;
  sum.rejected_candidates += s.rejected_candidates;
  sum.illumination_skips += s.illumination_skips;
  sum.silhouette_detections += s.silhouette_detections;
  sum.background_candidates += s.background_candidates;
}

// When a stage took up the item it is busy with (monotonic ns; 0: idle,
// waiting for its input). Written by the stage, read by progress().
class BusySince {
 public:
  void Begin() { since_.store(MonotonicNs()); }
  void End() { since_.store(0); }
  bool StuckFor(std::int64_t limit_ns) const {
    const std::int64_t t = since_.load();
    return t != 0 && MonotonicNs() - t > limit_ns;
  }

 private:
  std::atomic<std::int64_t> since_{0};
};

// Why a frame cannot be tracked, or nothing: another size or type than the
// camera's, or not after the previous frame.
std::optional<std::string> BadFrame(const video::Frame& f, camera::ImageSize size,
                                    std::int64_t last_index, TimeNs last_utc) {
  if (f.plane.cols != size.width || f.plane.rows != size.height)
    return fmt::format("frame {} is {}x{}, not the camera's {}x{}", f.index, f.plane.cols,
                       f.plane.rows, size.width, size.height);
  if (f.plane.type() != CV_8UC1)
    return fmt::format("frame {} is not an 8-bit single-plane image", f.index);
  if (f.index <= last_index)
    return fmt::format("frame {} does not come after frame {}", f.index, last_index);
  if (f.utc <= last_utc) return fmt::format("frame {}'s stamp is not after the last", f.index);
  return std::nullopt;
}

void Add(fusion::AssociationStats& sum, const fusion::AssociationStats& s) {
  sum.offered += s.offered;
  sum.passed += s.passed;
  sum.held += s.held;
  sum.evaluations += s.evaluations;
  sum.consistent += s.consistent;
  sum.selections += s.selections;
  sum.switches += s.switches;
  sum.wholes += s.wholes;
  sum.ended += s.ended;
}

}  // namespace

std::string_view ToString(DepartureEnd e) {
  switch (e) {
    case DepartureEnd::kTracksEnded:
      return "tracks-ended";
    case DepartureEnd::kTooLong:
      return "too-long";
    case DepartureEnd::kStreamEnded:
      return "stream-ended";
    case DepartureEnd::kFusionFault:
      return "fusion-fault";
    case DepartureEnd::kRecovered:
      return "recovered";
  }
  return "?";
}

std::string DepartureOptions::Validate() const {
  if (!(end_after_s > 0) || !std::isfinite(end_after_s)) return "departure.end_after_s must be > 0";
  if (!(max_length_s > end_after_s) || !std::isfinite(max_length_s))
    return "departure.max_length_s must be finite and > departure.end_after_s";
  if (!(preroll_s >= 0) || !std::isfinite(preroll_s)) return "departure.preroll_s must be >= 0";
  if (!(tick_s > 0) || !std::isfinite(tick_s)) return "departure.tick_s must be > 0";
  return {};
}

std::string PipelineOptions::Validate() const {
  if (frame_queue_capacity == 0) return "frame_queue_capacity must be at least 1";
  if (observation_queue_capacity == 0) return "observation_queue_capacity must be at least 1";
  if (output_queue_capacity == 0) return "output_queue_capacity must be at least 1";
  if (!(pixel_sigma_px > 0)) return "pixel_sigma_px must be > 0";
  if (max_merge_wait.count() < 0) return "max_merge_wait must be >= 0";
  if (!(stuck_after_s > 0) || !std::isfinite(stuck_after_s)) return "stuck_after_s must be > 0";
  if (const auto why = association.Validate(); !why.empty()) return "association: " + why;
  if (const auto why = departure.Validate(); !why.empty()) return why;
  return fusion.Validate();
}

bool PipelineResult::ok() const {
  if (!fusion_error.empty() || sink_errors > 0) return false;
  for (const auto& c : cameras)
    if (!c.error.empty()) return false;
  return true;
}

struct Pipeline::Impl {
  // Per-camera state. Each field is written by one stage's thread; the
  // atomics are also read by progress().
  struct Camera {
    CameraStream stream;
    int index = 0;  // in the pipeline's order
    std::unique_ptr<track::MultiTracker> tracker;
    std::unique_ptr<BoundedQueue<video::Frame>> frames;
    std::unique_ptr<BoundedQueue<io::Observation2d>> observations;
    std::atomic<std::int64_t> frames_read{0};
    std::atomic<std::int64_t> bad_frames{0}, tracker_resets{0};
    BusySince tracking;                // the tracker stage's
    track::TrackerStats past_tracker;  // of the trackers reset before this one
    // Added to the ids of the tracker's tracks: a reset tracker's ids go on
    // after its predecessor's, so the fusion never mixes the two.
    int track_id_offset = 0;
    int max_track_id = -1;   // as offset
    std::string last_fault;  // under Impl::fault_mutex
    std::atomic<bool> stop_source{false};
    std::int64_t expected_frames = -1;
    double source_busy_s = 0, tracker_busy_s = 0;
    std::int64_t late = 0;
    std::int64_t unordered_in_track = 0;
    TrackOrder order;  // of the detections offered to the fusion
    std::string source_error, tracker_error;
    // Fusion thread: observations kept for the next departure's preroll
    // (GPS stamp, observation), oldest first.
    std::deque<std::pair<TimeNs, io::Observation2d>> recent;
    io::Track2d track;  // writer thread, with keep_run_history
  };

  PipelineOptions options;
  Sink* sink = nullptr;
  std::vector<std::unique_ptr<Camera>> cams;
  std::vector<const camera::Camera*> models;
  std::vector<std::string> names;
  std::unique_ptr<BoundedQueue<OutputItem>> output;
  // Fusion thread: the filter and the selector of the departure in the
  // making (made afresh when one is handed over), and the sums of those
  // before.
  std::unique_ptr<fusion::StereoFilter> filter;
  std::unique_ptr<fusion::HypothesisSelector> selector;
  fusion::FilterStats past_filter_stats;
  fusion::AssociationStats past_association_stats;
  std::optional<DepartureSession> open;  // the departure in progress
  TimeNs last_new_state_t = 0;
  int departures_closed = 0;
  std::int64_t past_states = 0;

  std::vector<std::thread> threads;
  std::atomic<bool> stop{false};
  std::atomic<std::int64_t> states{0};
  std::atomic<int> departures{0};  // handed to the sink (writer thread)
  std::atomic<bool> done{false};
  std::atomic<int> stages_running{0};
  BusySince fusing, writing;
  std::atomic<std::int64_t> fusion_faults{0};
  mutable std::mutex fault_mutex;
  std::string last_fault;  // the last fault of any stage
  // A fault of the fusion (camera null) or of a camera's stage.
  void Fault(Camera* camera, const std::string& what) {
    const std::lock_guard lock(fault_mutex);
    last_fault = (camera ? camera->stream.name : std::string("fusion")) + ": " + what;
    if (camera) camera->last_fault = what;
  }
  LatencyWindow latency;
  std::int64_t pending_frame_mono_ns = 0;  // fusion thread: the pending state's frame
  bool started = false, joined = false;
  double fusion_busy_s = 0;
  std::string fusion_error;
  Clock::time_point t_start;
  // Writer thread.
  std::vector<fusion::FusedState> run_filtered, run_smoothed;
  int run_segments = 0;
  std::int64_t sink_errors = 0;
  std::string first_sink_error, first_smoother_error;

  void MakeFusion() {
    filter = std::make_unique<fusion::StereoFilter>(models, names, options.fusion);
    if (models.size() >= 2)
      selector = std::make_unique<fusion::HypothesisSelector>(models, options.association);
  }

  void SourceLoop(Camera& c) {
    auto& src = *c.stream.source;
    std::optional<TimeNs> utc0;
    Clock::time_point wall0;
    try {
      while (!stop.load() && !c.stop_source.load()) {
        const auto t0 = Clock::now();
        auto frame = src.Next();
        c.source_busy_s += SecondsSince(t0);
        if (!frame) break;
        if (frame->mono_ns == 0) frame->mono_ns = MonotonicNs();  // a live source stamps its own
        if (options.realtime) {
          if (!utc0) {
            utc0 = frame->utc;
            wall0 = Clock::now();
          }
          std::this_thread::sleep_until(wall0 + std::chrono::nanoseconds(frame->utc - *utc0));
        }
        c.frames_read.fetch_add(1);
        c.frames->Push(std::move(*frame));
      }
    } catch (const std::exception& e) {
      c.source_error = e.what();
      spdlog::error("{}: {}", c.stream.name, e.what());
    }
    c.frames->Close();
  }

  // Releases what the tracker gives, its track ids moved past any reset
  // tracker's.
  void Release(Camera& c, std::vector<io::Observation2d>& released) {
    for (auto& obs : released) {
      if (obs.track >= 0) {
        obs.track += c.track_id_offset;
        c.max_track_id = std::max(c.max_track_id, obs.track);
      }
    }
  }

  // A tracker exception: its tracks are over; a fresh tracker goes on.
  void ResetTracker(Camera& c, const std::string& what) {
    const std::int64_t n = c.tracker_resets.fetch_add(1) + 1;
    if (n == 1 || n % 100 == 0)
      spdlog::error("{}: tracker fault (reset {}): {}; its tracks start afresh", c.stream.name, n,
                    what);
    Fault(&c, what);
    std::vector<io::Observation2d> held;
    try {
      held = c.tracker->Flush();
    } catch (const std::exception&) {
      held.clear();  // what it held is lost with it
    }
    Release(c, held);
    for (auto& obs : held) c.observations->Push(std::move(obs));
    Add(c.past_tracker, c.tracker->stats());
    c.tracker = std::make_unique<track::MultiTracker>(c.stream.source->size(), c.stream.tracker);
    c.track_id_offset = c.max_track_id + 1;
  }

  void TrackerLoop(Camera& c) {
    bool failed = false;
    std::int64_t last_index = std::numeric_limits<std::int64_t>::min();
    TimeNs last_utc = std::numeric_limits<TimeNs>::min();
    const TimeNs tick = FromSeconds(options.departure.tick_s);
    TimeNs last_sent = std::numeric_limits<TimeNs>::min();
    // Live: the last frame's stamp (as the tracker's watermark) and arrival.
    TimeNs last_watermark = std::numeric_limits<TimeNs>::min();
    std::int64_t last_frame_mono_ns = 0;
    // The arrival of the last frames by index, for the observations the
    // tracker releases (it holds them a few frames).
    std::vector<std::pair<std::int64_t, std::int64_t>> arrivals(256, {-1, 0});
    const auto silence = std::chrono::duration_cast<std::chrono::microseconds>(
        std::chrono::duration<double>(options.departure.end_after_s));
    const auto poll = std::chrono::duration_cast<std::chrono::microseconds>(
        std::chrono::duration<double>(options.departure.tick_s));
    for (;;) {
      bool timed_out = false;
      std::optional<video::Frame> frame =
          options.live ? c.frames->PopFor(poll, timed_out) : c.frames->Pop();
      if (!frame && !timed_out) break;  // the stream has ended
      if (!frame) {
        // Silent. After end_after_s its tracks are over: release them, then
        // let its time run on with the monotonic clock.
        if (failed || last_frame_mono_ns == 0 ||
            last_watermark == std::numeric_limits<TimeNs>::min())
          continue;
        const std::int64_t silent_ns = MonotonicNs() - last_frame_mono_ns;
        if (silent_ns < std::chrono::duration_cast<std::chrono::nanoseconds>(silence).count())
          continue;
        auto held = c.tracker->Flush();
        Release(c, held);
        for (auto& obs : held) {
          last_sent = std::max(last_sent, obs.t);
          c.observations->Push(std::move(obs));
        }
        const TimeNs w = last_watermark + silent_ns;
        if (last_sent == std::numeric_limits<TimeNs>::min() || w - last_sent >= tick) {
          io::Observation2d mark;
          mark.t = w;
          mark.state = io::DetectionState::kNone;
          last_sent = w;
          c.observations->Push(std::move(mark));
        }
        continue;
      }
      if (failed) continue;  // drain, so the source never blocks on us
      if (auto why = BadFrame(*frame, c.stream.source->size(), last_index, last_utc)) {
        const std::int64_t n = c.bad_frames.fetch_add(1) + 1;
        if (n == 1 || n % 100 == 0)
          spdlog::warn("{}: skipped ({} so far): {}", c.stream.name, n, *why);
        Fault(&c, *why);
        continue;
      }
      last_index = frame->index;
      last_utc = frame->utc;
      last_frame_mono_ns = frame->mono_ns;
      arrivals[static_cast<std::size_t>(frame->index) % arrivals.size()] = {frame->index,
                                                                            frame->mono_ns};
      try {
        c.tracking.Begin();
        if (options.faults) options.faults->BeforeTrack(c.index, frame->index);
        const auto t0 = Clock::now();
        auto released = c.tracker->Process(*frame);
        c.tracker_busy_s += SecondsSince(t0);
        Release(c, released);
        for (auto& obs : released) {
          last_sent = std::max(last_sent, obs.t);
          if (obs.frame >= 0) {
            const auto& a = arrivals[static_cast<std::size_t>(obs.frame) % arrivals.size()];
            if (a.first == obs.frame) obs.frame_mono_ns = a.second;
          }
          c.observations->Push(std::move(obs));
        }
        // Nothing seen for a while: say how far this camera's stream is.
        const TimeNs w = c.tracker->watermark();
        last_watermark = w;
        if (released.empty() && w != std::numeric_limits<TimeNs>::min() &&
            (last_sent == std::numeric_limits<TimeNs>::min() || w - last_sent >= tick)) {
          io::Observation2d mark;
          mark.t = w;
          mark.frame = frame->index;
          mark.state = io::DetectionState::kNone;
          last_sent = w;
          c.observations->Push(std::move(mark));
        }
      } catch (const std::exception& e) {
        try {
          ResetTracker(c, e.what());
        } catch (const std::exception& fatal) {  // a tracker that cannot be made again
          c.tracker_error = fatal.what();
          spdlog::error("{}: {}", c.stream.name, fatal.what());
          failed = true;
          c.stop_source.store(true);
        }
      }
      c.tracking.End();
    }
    // What was measured before an error is still delivered.
    try {
      auto held = c.tracker->Flush();
      Release(c, held);
      for (auto& obs : held) c.observations->Push(std::move(obs));
    } catch (const std::exception& e) {
      Fault(&c, e.what());
    }
    c.observations->Close();
  }

  // An observation of camera `cam` at GPS time t goes to the writer, and
  // to the departure in progress or the preroll.
  void Forward(int cam, TimeNs t, io::Observation2d obs) {
    auto& c = *cams[static_cast<std::size_t>(cam)];
    if (open) {
      open->tracks[static_cast<std::size_t>(cam)].obs.push_back(obs);
    } else {
      c.recent.emplace_back(t, obs);
    }
    output->Push(ObservationItem{cam, std::move(obs)});
  }

  // Stream time has reached t: drop preroll older than needed.
  void TrimPreroll(TimeNs t) {
    const TimeNs keep = FromSeconds(options.departure.preroll_s);
    for (auto& c : cams)
      while (!c->recent.empty() && t - c->recent.front().first > keep) c->recent.pop_front();
  }

  void OpenDeparture(TimeNs t) {
    DepartureSession d;
    d.number = departures_closed + 1;
    d.first_state_t = t;
    const TimeNs from = t - FromSeconds(options.departure.preroll_s);
    for (auto& c : cams) {
      io::Track2d tr;
      tr.camera = c->track.camera;
      tr.base = c->track.base;
      for (auto& [ts, o] : c->recent)
        if (ts >= from) tr.obs.push_back(std::move(o));
      c->recent.clear();
      d.tracks.push_back(std::move(tr));
    }
    output->Push(DepartureStartItem{d.number, t});
    open = std::move(d);
  }

  // Hands the departure in progress to the writer; the next one starts
  // with a fresh filter and selector.
  // A state goes to the writer; its latency from its frame's arrival is
  // counted.
  void EmitState(const fusion::FusedState& state) {
    if (pending_frame_mono_ns > 0) latency.Add(MonotonicNs() - pending_frame_mono_ns);
    output->Push(state);
  }

  // A fusion exception: the departure in progress is closed with what it
  // had, marked; without one the filter and selector start afresh.
  void FusionFault(const std::string& what, std::optional<fusion::FusedState>& pending) {
    const std::int64_t n = fusion_faults.fetch_add(1) + 1;
    if (fusion_error.empty()) fusion_error = what;
    Fault(nullptr, what);
    spdlog::error("fusion fault ({} so far): {}; {}", n, what,
                  open ? "the departure in progress is closed and written" : "it starts afresh");
    if (open) {
      CloseDeparture(DepartureEnd::kFusionFault, pending, what);
      return;
    }
    pending.reset();
    Add(past_filter_stats, filter->stats());
    if (selector) Add(past_association_stats, selector->stats());
    past_states += static_cast<std::int64_t>(filter->Filtered().size());
    MakeFusion();
  }

  void CloseDeparture(DepartureEnd why, std::optional<fusion::FusedState>& pending,
                      std::string fault = {}) {
    if (pending) {
      EmitState(*pending);
      pending.reset();
    }
    if (!open) return;
    auto d = std::make_shared<DepartureSession>(std::move(*open));
    open.reset();
    d->end = why;
    d->fault = std::move(fault);
    d->filtered = filter->Filtered();
    try {
      d->smoothed = filter->Smoothed();
    } catch (const std::exception& e) {
      d->smoother_error = e.what();
      spdlog::error("departure {}: smoother: {}", d->number, e.what());
    }
    d->fusion_stats = filter->stats();
    if (selector) d->association_stats = selector->stats();
    Add(past_filter_stats, filter->stats());
    if (selector) Add(past_association_stats, selector->stats());
    past_states += static_cast<std::int64_t>(d->filtered.size());
    MakeFusion();
    if (d->filtered.empty()) return;  // its states were all of a part, dropped
    ++departures_closed;
    d->number = departures_closed;
    d->first_state_t = d->filtered.front().t;
    d->last_state_t = d->filtered.back().t;
    for (auto& tr : d->tracks)
      std::stable_sort(tr.obs.begin(), tr.obs.end(),
                       [](const auto& a, const auto& b) { return a.t < b.t; });
    output->Push(std::shared_ptr<const DepartureSession>(std::move(d)));
  }

  // Offers a detection to the selector and the filter; a new state becomes
  // `pending`. Returns whether the selector took it as the departure's.
  bool Fuse(int cam, TimeNs t, const io::Observation2d& obs,
            std::optional<fusion::FusedState>& pending) {
    fusion::PixelMeasurement m;
    m.t = t;
    m.camera = cam;
    m.px = obs.px;
    m.sigma_px = std::max(obs.sigma_px, options.pixel_sigma_px);
    m.frame = obs.frame;
    m.area_px = obs.area_px;
    if (!obs.bbox.empty()) m.extent_px = std::max(obs.bbox.width, obs.bbox.height);
    // Only the hypothesis the selector takes for the departure.
    const fusion::AssociationStats before_offer =
        selector ? selector->stats() : fusion::AssociationStats{};
    const bool take = !selector || selector->Offer(obs.track, m);
    if (selector && selector->stats().wholes != before_offer.wholes) {
      // The states since the part was selected are of the part.
      filter->Restart(selector->part_selected_since());
      if (pending && pending->t >= selector->part_selected_since()) pending.reset();
    } else if (selector && selector->stats().switches != before_offer.switches) {
      filter->Restart();  // the filter's track is of the object no longer selected
    }
    const auto outcome = take ? filter->Add(m) : fusion::Outcome::kGated;
    // A new state: an accepted update, an initialisation, or a reset
    // that started a new segment at once (a confirmed restart may
    // replace more states than it adds, so ask for the live track).
    if (outcome == fusion::Outcome::kAccepted || outcome == fusion::Outcome::kInitialised ||
        (outcome == fusion::Outcome::kReset && filter->Current())) {
      pending = filter->Current();
      pending_frame_mono_ns = obs.frame_mono_ns;
      if (!open) OpenDeparture(pending->t);
      last_new_state_t = pending->t;
      states.store(past_states + static_cast<std::int64_t>(filter->Filtered().size()));
    }
    return take;
  }

  // Merges the cameras' observations in GPS time order (camera stamp +
  // clock offset), feeds the detections to the filter, cuts the stream
  // into departures and forwards everything to the writer.
  void FusionLoop() {
    std::vector<BoundedQueue<io::Observation2d>*> inputs;
    for (auto& c : cams) inputs.push_back(c->observations.get());
    OrderedMerge<io::Observation2d> merge(
        inputs,
        [this](int i, const io::Observation2d& o) {
          return o.t + FromSeconds(cams[static_cast<std::size_t>(i)]->stream.clock_offset_s);
        },
        options.max_merge_wait);
    const TimeNs end_after = FromSeconds(options.departure.end_after_s);
    const TimeNs max_length = FromSeconds(options.departure.max_length_s);
    std::optional<fusion::FusedState> pending;  // emitted once its time is complete
    while (auto item = merge.Next()) {
      fusing.Begin();
      Step(*item, pending, end_after, max_length);
      fusing.End();
    }
    CloseDeparture(DepartureEnd::kStreamEnded, pending);
    output->Close();
  }

  // One merged observation through the fusion stage.
  void Step(OrderedMerge<io::Observation2d>::Item& item, std::optional<fusion::FusedState>& pending,
            TimeNs end_after, TimeNs max_length) {
    const int next = item.input;
    io::Observation2d obs = std::move(item.value);
    const TimeNs t = item.t;
    if (item.late) {  // only after a live camera was given up on: recorded, not fused
      if (IsTick(obs)) return;
      ++cams[next]->late;
      obs.fused = 0;
      Forward(next, t, std::move(obs));
      return;
    }
    if (open && t - last_new_state_t > end_after) {
      CloseDeparture(DepartureEnd::kTracksEnded, pending);
    } else if (open && t - open->first_state_t > max_length) {
      spdlog::warn("departure {} has lasted {:.0f} s: closed", departures_closed + 1,
                   options.departure.max_length_s);
      CloseDeparture(DepartureEnd::kTooLong, pending);
    }
    if (!open) TrimPreroll(t);
    if (pending && t > pending->t) {
      EmitState(*pending);
      pending.reset();
    }
    if (IsTick(obs)) return;
    bool in_track_order = true;
    if (obs.state == io::DetectionState::kDetected) {
      in_track_order = cams[next]->order.Accept(obs.track, t);
      if (!in_track_order) {
        ++cams[next]->unordered_in_track;
        obs.fused = 0;
      }
    }
    if (in_track_order && obs.state == io::DetectionState::kDetected) {
      const auto t0 = Clock::now();
      try {
        if (options.faults) options.faults->BeforeFuse(next, t);
        obs.fused = Fuse(next, t, obs, pending) ? 1 : 0;
      } catch (const std::exception& e) {
        obs.fused = 0;
        Forward(next, t, std::move(obs));  // recorded with the departure it closes
        FusionFault(e.what(), pending);
        fusion_busy_s += SecondsSince(t0);
        return;
      }
      fusion_busy_s += SecondsSince(t0);
    }
    Forward(next, t, std::move(obs));
  }

  template <typename F>
  void CallSink(F&& call) {
    if (!sink) return;
    try {
      call();
    } catch (const std::exception& e) {
      if (sink_errors++ == 0) first_sink_error = e.what();
      spdlog::error("writer: {}", e.what());
    }
  }

  void WriterLoop() {
    while (auto item = output->Pop()) {
      writing.Begin();
      Write(*item);
      writing.End();
    }
  }

  void Write(OutputItem& item) {
    if (auto* o = std::get_if<ObservationItem>(&item)) {
      if (options.keep_run_history) cams[o->camera]->track.obs.push_back(o->obs);
      CallSink([&] { sink->OnObservation(o->camera, o->obs); });
    } else if (auto* st = std::get_if<fusion::FusedState>(&item)) {
      CallSink([&] { sink->OnState(*st); });
    } else if (auto* start = std::get_if<DepartureStartItem>(&item)) {
      CallSink([&] { sink->OnDepartureStart(start->number, start->t); });
    } else {
      const auto& d = *std::get<std::shared_ptr<const DepartureSession>>(item);
      if (options.keep_run_history) {
        int segments = 0;
        for (auto [from, to] :
             {std::pair{&d.filtered, &run_filtered}, std::pair{&d.smoothed, &run_smoothed}}) {
          for (fusion::FusedState s : *from) {
            segments = std::max(segments, s.segment + 1);
            s.segment += run_segments;
            to->push_back(std::move(s));
          }
        }
        run_segments += segments;
      }
      if (!d.smoother_error.empty() && first_smoother_error.empty())
        first_smoother_error = d.smoother_error;
      CallSink([&] { sink->OnDeparture(d); });
      departures.fetch_add(1);
    }
  }
};

bool TrackOrder::Accept(int track, TimeNs t) {
  const auto [at, fresh] = last_.try_emplace(track, t);
  if (!fresh && t <= at->second) return false;
  at->second = t;
  if (last_.size() > 64) {
    std::erase_if(last_, [&](const auto& e) { return t - e.second > forget_after_; });
  }
  return true;
}

Pipeline::Pipeline(std::vector<CameraStream> streams, const PipelineOptions& options, Sink* sink)
    : impl_(std::make_unique<Impl>()) {
  if (const auto why = options.Validate(); !why.empty())
    throw ConfigError("pipeline options: " + why);
  if (streams.empty()) throw ConfigError("pipeline: no camera streams");
  impl_->options = options;
  impl_->sink = sink;
  std::vector<const camera::Camera*> cameras;
  std::vector<std::string> names;
  for (auto& s : streams) {
    if (!s.source) throw ConfigError(fmt::format("pipeline: camera '{}' has no source", s.name));
    if (!s.camera) throw ConfigError(fmt::format("pipeline: camera '{}' has no model", s.name));
    auto c = std::make_unique<Impl::Camera>();
    c->index = static_cast<int>(impl_->cams.size());
    c->tracker = std::make_unique<track::MultiTracker>(s.source->size(), s.tracker);
    c->frames = std::make_unique<BoundedQueue<video::Frame>>(options.frame_queue_capacity,
                                                             options.frame_policy);
    c->observations = std::make_unique<BoundedQueue<io::Observation2d>>(
        options.observation_queue_capacity, OverflowPolicy::kBlock);
    c->expected_frames = s.source->expected_frames();
    c->track.camera = s.name;
    c->track.base = s.source->time_base();
    cameras.push_back(s.camera);
    names.push_back(s.name);
    c->stream = std::move(s);
    impl_->cams.push_back(std::move(c));
  }
  impl_->output = std::make_unique<BoundedQueue<OutputItem>>(options.output_queue_capacity,
                                                             OverflowPolicy::kBlock);
  impl_->models = std::move(cameras);
  impl_->names = std::move(names);
  impl_->MakeFusion();
}

Pipeline::~Pipeline() {
  if (impl_ && impl_->started && !impl_->joined) {
    RequestStop();
    for (auto& t : impl_->threads)
      if (t.joinable()) t.join();
  }
}

void Pipeline::Start() {
  if (impl_->started) return;
  impl_->started = true;
  impl_->t_start = Clock::now();
  auto& im = *impl_;
  // Each stage counts itself out when its thread ends (for a watchdog).
  // Threads are named ("src:master", "track:master", "fusion", "writer";
  // at most 15 characters) for top -H, gdb and the CPU split by stage
  // (bench/service_load.sh).
  const auto stage = [&im](std::string name, auto body) {
    im.stages_running.fetch_add(1);
    im.threads.emplace_back([&im, body, name = name.substr(0, 15)] {
      pthread_setname_np(pthread_self(), name.c_str());
      body();
      im.stages_running.fetch_sub(1);
    });
  };
  stage("writer", [&im] { im.WriterLoop(); });
  stage("fusion", [&im] { im.FusionLoop(); });
  for (auto& c : im.cams) {
    Impl::Camera* cam = c.get();
    stage("track:" + cam->stream.name, [&im, cam] { im.TrackerLoop(*cam); });
    stage("src:" + cam->stream.name, [&im, cam] { im.SourceLoop(*cam); });
  }
}

void Pipeline::RequestStop() {
  impl_->stop.store(true);
  for (auto& c : impl_->cams) c->stream.source->Interrupt();
}

PipelineResult Pipeline::Wait() {
  auto& im = *impl_;
  if (!im.started) Start();
  if (im.joined) throw std::logic_error("Pipeline::Wait called twice");
  for (auto& t : im.threads) t.join();
  im.joined = true;
  PipelineResult r;
  for (auto& c : im.cams) {
    CameraReport rep;
    rep.name = c->stream.name;
    rep.frames_read = c->frames_read.load();
    rep.expected_frames = c->expected_frames;
    rep.frame_queue = c->frames->counters();
    rep.observation_queue = c->observations->counters();
    rep.tracker = c->past_tracker;
    Add(rep.tracker, c->tracker->stats());
    rep.bad_frames = c->bad_frames.load();
    rep.tracker_resets = c->tracker_resets.load();
    rep.late_observations = c->late;
    rep.unordered_in_track = c->unordered_in_track;
    rep.source_busy_s = c->source_busy_s;
    rep.tracker_busy_s = c->tracker_busy_s;
    rep.error = !c->source_error.empty() ? c->source_error : c->tracker_error;
    r.cameras.push_back(std::move(rep));
    r.tracks.push_back(std::move(c->track));
  }
  r.filtered = std::move(im.run_filtered);
  r.smoothed = std::move(im.run_smoothed);
  r.departures = im.departures.load();
  r.fusion_error = im.fusion_error;
  r.fusion_faults = im.fusion_faults.load();
  {
    const std::lock_guard lock(im.fault_mutex);
    for (std::size_t i = 0; i < r.cameras.size(); ++i)
      r.cameras[i].last_fault = im.cams[i]->last_fault;
  }
  if (r.fusion_error.empty() && !im.first_smoother_error.empty())
    r.fusion_error = "smoother: " + im.first_smoother_error;
  r.fusion_stats = im.past_filter_stats;
  Add(r.fusion_stats, im.filter->stats());
  r.association_stats = im.past_association_stats;
  if (im.selector) Add(r.association_stats, im.selector->stats());
  r.sink_errors = im.sink_errors;
  r.first_sink_error = im.first_sink_error;
  r.output_queue = im.output->counters();
  r.fusion_busy_s = im.fusion_busy_s;
  r.wall_s = SecondsSince(im.t_start);
  im.done.store(true);
  return r;
}

Progress Pipeline::progress() const {
  Progress p;
  for (const auto& c : impl_->cams) {
    p.frames_read.push_back(c->frames_read.load());
    p.expected_frames.push_back(c->expected_frames);
    p.frames_dropped.push_back(c->frames->counters().dropped);
    p.bad_frames.push_back(c->bad_frames.load());
    p.tracker_resets.push_back(c->tracker_resets.load());
  }
  p.fusion_faults = impl_->fusion_faults.load();
  {
    const std::lock_guard lock(impl_->fault_mutex);
    p.last_fault = impl_->last_fault;
  }
  const auto limit = static_cast<std::int64_t>(impl_->options.stuck_after_s * 1e9);
  for (const auto& c : impl_->cams) p.stuck_stages += c->tracking.StuckFor(limit) ? 1 : 0;
  p.stuck_stages += impl_->fusing.StuckFor(limit) ? 1 : 0;
  p.stuck_stages += impl_->writing.StuckFor(limit) ? 1 : 0;
  std::tie(p.latency_p50_ms, p.latency_p99_ms, p.latency_samples) = impl_->latency.Quantiles();
  p.stages_running = impl_->stages_running.load();
  p.stages_total = static_cast<int>(2 + 2 * impl_->cams.size());
  p.states = impl_->states.load();
  p.departures = impl_->departures.load();
  p.done = impl_->done.load();
  return p;
}

PipelineResult RunPipeline(std::vector<CameraStream> streams, const PipelineOptions& options,
                           Sink* sink) {
  Pipeline p(std::move(streams), options, sink);
  p.Start();
  return p.Wait();
}

}  // namespace deptrack::pipeline
