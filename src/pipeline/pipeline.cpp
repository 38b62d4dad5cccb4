#include "deptrack/pipeline/pipeline.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <mutex>
#include <variant>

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

// What the fusion stage hands the writer.
struct ObservationItem {
  int camera = 0;
  io::Observation2d obs;
};
using OutputItem = std::variant<ObservationItem, fusion::FusedState>;

}  // namespace

std::string PipelineOptions::Validate() const {
  if (frame_queue_capacity == 0) return "frame_queue_capacity must be at least 1";
  if (observation_queue_capacity == 0) return "observation_queue_capacity must be at least 1";
  if (output_queue_capacity == 0) return "output_queue_capacity must be at least 1";
  if (!(pixel_sigma_px > 0)) return "pixel_sigma_px must be > 0";
  if (max_merge_wait.count() < 0) return "max_merge_wait must be >= 0";
  if (const auto why = association.Validate(); !why.empty()) return "association: " + why;
  return fusion.Validate();
}

bool PipelineResult::ok() const {
  if (!fusion_error.empty()) return false;
  for (const auto& c : cameras)
    if (!c.error.empty()) return false;
  return true;
}

struct Pipeline::Impl {
  // Per-camera state. Each field is written by one stage's thread; the
  // atomics are also read by progress().
  struct Camera {
    CameraStream stream;
    std::unique_ptr<track::MultiTracker> tracker;
    std::unique_ptr<BoundedQueue<video::Frame>> frames;
    std::unique_ptr<BoundedQueue<io::Observation2d>> observations;
    std::atomic<std::int64_t> frames_read{0};
    std::atomic<bool> stop_source{false};
    std::int64_t expected_frames = -1;
    double source_busy_s = 0, tracker_busy_s = 0;
    std::int64_t late = 0;
    std::int64_t unordered_in_track = 0;
    TrackOrder order;  // of the detections offered to the fusion
    std::string source_error, tracker_error;
    io::Track2d track;  // writer thread
  };

  PipelineOptions options;
  Sink* sink = nullptr;
  std::vector<std::unique_ptr<Camera>> cams;
  std::unique_ptr<BoundedQueue<OutputItem>> output;
  std::unique_ptr<fusion::StereoFilter> filter;
  std::unique_ptr<fusion::HypothesisSelector> selector;
  std::vector<std::thread> threads;
  std::atomic<bool> stop{false};
  std::atomic<std::int64_t> states{0};
  std::atomic<bool> done{false};
  bool started = false, joined = false;
  double fusion_busy_s = 0;
  std::string fusion_error;
  Clock::time_point t_start;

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
        frame->mono_ns = MonotonicNs();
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

  void TrackerLoop(Camera& c) {
    bool failed = false;
    while (auto frame = c.frames->Pop()) {
      if (failed) continue;  // drain, so the source never blocks on us
      try {
        const auto t0 = Clock::now();
        auto released = c.tracker->Process(*frame);
        c.tracker_busy_s += SecondsSince(t0);
        for (auto& obs : released) c.observations->Push(std::move(obs));
      } catch (const std::exception& e) {
        c.tracker_error = e.what();
        spdlog::error("{}: {}", c.stream.name, e.what());
        failed = true;
        c.stop_source.store(true);
      }
    }
    // What was measured before an error is still delivered.
    for (auto& obs : c.tracker->Flush()) c.observations->Push(std::move(obs));
    c.observations->Close();
  }

  // Merges the cameras' observations in GPS time order (camera stamp +
  // clock offset), feeds the detections to the filter and forwards
  // everything to the writer.
  void FusionLoop() {
    std::vector<BoundedQueue<io::Observation2d>*> inputs;
    for (auto& c : cams) inputs.push_back(c->observations.get());
    OrderedMerge<io::Observation2d> merge(
        inputs,
        [this](int i, const io::Observation2d& o) {
          return o.t + FromSeconds(cams[static_cast<std::size_t>(i)]->stream.clock_offset_s);
        },
        options.max_merge_wait);
    std::optional<fusion::FusedState> pending;  // emitted once its time is complete
    bool fusion_failed = false;
    while (auto item = merge.Next()) {
      const int next = item->input;
      io::Observation2d obs = std::move(item->value);
      const TimeNs t = item->t;
      if (item->late) {  // only after a live camera was given up on: recorded, not fused
        ++cams[next]->late;
        obs.fused = 0;
        output->Push(ObservationItem{next, std::move(obs)});
        continue;
      }
      if (pending && t > pending->t) {
        output->Push(*pending);
        pending.reset();
      }
      bool in_track_order = true;
      if (obs.state == io::DetectionState::kDetected) {
        in_track_order = cams[next]->order.Accept(obs.track, t);
        if (!in_track_order) {
          ++cams[next]->unordered_in_track;
          obs.fused = 0;
        }
      }
      if (!fusion_failed && in_track_order && obs.state == io::DetectionState::kDetected) {
        try {
          const auto t0 = Clock::now();
          fusion::PixelMeasurement m;
          m.t = t;
          m.camera = next;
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
          obs.fused = take ? 1 : 0;
          const auto outcome = take ? filter->Add(m) : fusion::Outcome::kGated;
          // A new state: an accepted update, an initialisation, or a reset
          // that started a new segment at once (a confirmed restart may
          // replace more states than it adds, so ask for the live track).
          if (outcome == fusion::Outcome::kAccepted || outcome == fusion::Outcome::kInitialised ||
              (outcome == fusion::Outcome::kReset && filter->Current())) {
            pending = filter->Current();
            states.store(static_cast<std::int64_t>(filter->Filtered().size()));
          }
          fusion_busy_s += SecondsSince(t0);
        } catch (const std::exception& e) {
          fusion_error = e.what();
          spdlog::error("fusion: {}", e.what());
          fusion_failed = true;
        }
      }
      output->Push(ObservationItem{next, std::move(obs)});
    }
    if (pending) output->Push(*pending);
    output->Close();
  }

  void WriterLoop() {
    while (auto item = output->Pop()) {
      if (auto* o = std::get_if<ObservationItem>(&*item)) {
        cams[o->camera]->track.obs.push_back(o->obs);
        if (sink) sink->OnObservation(o->camera, o->obs);
      } else if (sink) {
        sink->OnState(std::get<fusion::FusedState>(*item));
      }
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
  impl_->filter = std::make_unique<fusion::StereoFilter>(cameras, names, options.fusion);
  if (cameras.size() >= 2)
    impl_->selector = std::make_unique<fusion::HypothesisSelector>(cameras, options.association);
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
  im.threads.emplace_back([&im] { im.WriterLoop(); });
  im.threads.emplace_back([&im] { im.FusionLoop(); });
  for (auto& c : im.cams) {
    Impl::Camera* cam = c.get();
    im.threads.emplace_back([&im, cam] { im.TrackerLoop(*cam); });
    im.threads.emplace_back([&im, cam] { im.SourceLoop(*cam); });
  }
}

void Pipeline::RequestStop() { impl_->stop.store(true); }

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
    rep.tracker = c->tracker->stats();
    rep.late_observations = c->late;
    rep.unordered_in_track = c->unordered_in_track;
    rep.source_busy_s = c->source_busy_s;
    rep.tracker_busy_s = c->tracker_busy_s;
    rep.error = !c->source_error.empty() ? c->source_error : c->tracker_error;
    r.cameras.push_back(std::move(rep));
    r.tracks.push_back(std::move(c->track));
  }
  r.filtered = im.filter->Filtered();
  r.fusion_error = im.fusion_error;
  if (im.fusion_error.empty()) {
    try {
      r.smoothed = im.filter->Smoothed();
    } catch (const std::exception& e) {
      r.fusion_error = std::string("smoother: ") + e.what();
    }
  }
  r.fusion_stats = im.filter->stats();
  if (im.selector) r.association_stats = im.selector->stats();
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
  }
  p.states = impl_->states.load();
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
