#include "deptrack/service/service.hpp"

#include <fmt/format.h>
#include <signal.h>
#include <spdlog/spdlog.h>
#include <systemd/sd-daemon.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <optional>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/pipeline/departure_record.hpp"
#include "deptrack/pipeline/side_camera.hpp"
#include "deptrack/service/config.hpp"
#include "deptrack/service/health.hpp"

namespace deptrack::service {
namespace {

using Steady = std::chrono::steady_clock;
using nlohmann::ordered_json;

// What departures the service has recorded (the recorder's hand-off runs
// on the writer thread; the main loop reads).
struct Tally {
  explicit Tally(const ServiceClock& c) : clock(c) {}
  const ServiceClock& clock;
  std::mutex m;
  std::string day;  // LocalDay of the count
  int today = 0;
  int total = 0;
  std::string last_folder;
  nlohmann::ordered_json last_sync = nullptr;  // the last departure's synchronisation check
  void Sync(const nlohmann::ordered_json& s) {
    const std::lock_guard lock(m);
    last_sync = s;
  }
  void Add(const std::string& folder) {
    const std::lock_guard lock(m);
    const std::string d = LocalDay(clock.Now());
    if (d != day) {
      day = d;
      today = 0;
    }
    ++today;
    ++total;
    last_folder = folder;
  }
  // Departures of the local day now (0 once the day has turned).
  int Today() {
    const std::lock_guard lock(m);
    return day == LocalDay(clock.Now()) ? today : 0;
  }
};

// The start of a departure folder's name ("20130726T115955.816Z-001"),
// or nothing for any other name.
std::optional<TimeNs> FolderStart(const std::string& name) {
  if (name.size() < 20 || name[8] != 'T' || name[15] != '.' || name[19] != 'Z') return std::nullopt;
  const std::string iso = name.substr(0, 4) + "-" + name.substr(4, 2) + "-" + name.substr(6, 2) +
                          "T" + name.substr(9, 2) + ":" + name.substr(11, 2) + ":" +
                          name.substr(13, 2) + name.substr(15, 5);
  const auto t = ParseUtc(iso);
  if (!t) return std::nullopt;
  return t->t;
}

// Departures already on disk that started today (local day): a restart
// does not reset the day's count.
void CountToday(Tally& t, const std::string& root) {
  const std::string today = LocalDay(t.clock.Now());
  t.day = today;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(root, ec)) {
    const std::string name = e.path().filename().string();
    if (!e.is_directory(ec) || name.front() == '.') continue;
    if (const auto start = FolderStart(name); start && LocalDay(*start) == today) ++t.today;
  }
}

// One camera's connection: a stereo camera's (the pipeline's stream
// `stream`) or the side camera's.
struct Link {
  std::string name;
  video::LiveSource* source = nullptr;  // owned by the pipeline or the side camera
  int stream = -1;                      // the pipeline's index; -1: the side camera
  const char* role() const { return stream < 0 ? "side" : "stereo"; }
};

// One run of the pipeline on the configured cameras.
struct Running {
  std::vector<std::unique_ptr<camera::Camera>> models;
  std::vector<Link> links;  // the stereo cameras in the pipeline's order, then the side camera
  std::unique_ptr<pipeline::SideCamera> side;
  std::unique_ptr<pipeline::DepartureRecorder> recorder;
  std::unique_ptr<pipeline::Pipeline> pipeline;
  Steady::time_point started = Steady::now();
  std::vector<std::int64_t> last_frames;  // per link, for fps
  Steady::time_point last_sample = Steady::now();
  // The link counters when the last departure was written (or the cameras
  // started): a departure's metadata gets what changed since (writer thread).
  std::vector<video::LiveSourceHealth> health_base;
  std::vector<std::int64_t> dropped_base;
  TimeNs health_since = NowUtc();
};

// Frames the pipeline dropped for a link (its tracker was behind); the
// side camera's ring never drops what a burst needs.
std::int64_t Dropped(const Link& l, const pipeline::Progress& p) {
  return l.stream < 0 ? 0 : p.frames_dropped[static_cast<std::size_t>(l.stream)];
}

// A stereo link's count from the pipeline's progress (the side camera is
// not tracked: 0).
std::int64_t Of(const Link& l, const std::vector<std::int64_t>& per_stream) {
  return l.stream < 0 ? 0 : per_stream[static_cast<std::size_t>(l.stream)];
}

// The cameras' health since the previous departure was written (or the
// cameras started): the window that holds this departure.
ordered_json HealthSinceLast(Running& r) {
  const auto progress = r.pipeline->progress();
  ordered_json cams = ordered_json::array();
  for (std::size_t i = 0; i < r.links.size(); ++i) {
    const auto h = r.links[i].source->health();
    const auto& b = r.health_base[i];
    const std::int64_t dropped = Dropped(r.links[i], progress);
    cams.push_back({{"name", r.links[i].name},
                    {"role", r.links[i].role()},
                    {"state", std::string(video::ToString(h.state))},
                    {"frames", h.frames - b.frames},
                    {"reconnects", h.losses - b.losses},
                    {"stalls", h.stalls - b.stalls},
                    {"frozen", h.frozen - b.frozen},
                    {"failed_connects", h.failed_opens - b.failed_opens},
                    {"refused", h.refused - b.refused},
                    {"frames_dropped", dropped - r.dropped_base[i]},
                    {"stream_clock", h.stream_clock}});
    r.health_base[i] = h;
    r.dropped_base[i] = dropped;
  }
  // What went wrong with any camera in the window, in one number: a
  // departure with faults > 0 was recorded through an outage.
  std::int64_t faults = 0;
  for (const auto& c : cams)
    for (const char* k : {"reconnects", "stalls", "frozen", "failed_connects", "refused"})
      faults += c[k].get<std::int64_t>();
  const TimeNs now = NowUtc();
  ordered_json j = {{"since_utc", FormatUtc(r.health_since, TimeBase::kUnixEpoch)},
                    {"until_utc", FormatUtc(now, TimeBase::kUnixEpoch)},
                    {"faults", faults},
                    {"cameras", cams}};
  r.health_since = now;
  return j;
}

std::unique_ptr<Running> Start(const ServiceSetup& s, Tally& tally, outbox::Outbox* out) {
  auto r = std::make_unique<Running>();
  std::vector<std::unique_ptr<video::FrameSource>> sources;
  for (std::size_t i = 0; i < s.config.cameras.size(); ++i) {
    const auto& cc = s.config.cameras[i];
    auto src = std::make_unique<video::LiveSource>(cc.source);
    r->links.push_back({cc.source.name, src.get(), static_cast<int>(i)});
    sources.push_back(std::move(src));
  }
  // The same wiring as replay's: one computation.
  pipeline::PipelineSetup setup = pipeline::SetUpPipeline(
      s.config.computation, s.calibrations, s.site, std::move(sources), pipeline::Flow::kLive);
  for (const auto& w : setup.warnings) spdlog::warn("{}", w);
  r->models = std::move(setup.models);
  if (const auto& sc = s.config.side_camera) {
    auto src = std::make_unique<video::LiveSource>(sc->source);
    r->links.push_back({sc->source.name, src.get(), -1});
    r->side = std::make_unique<pipeline::SideCamera>(std::move(src), sc->burst);
    r->side->Start();
  }
  pipeline::DepartureRecordOptions ro;
  ro.root = s.config.data_dir + "/departures";
  ro.site = &s.site;
  ro.site_file = s.config.site;
  ro.calibrations = s.calibrations;
  for (const auto& c : s.config.cameras) ro.calibration_files.push_back(c.calibration);
  ro.triangulation = pipeline::RawTriangulationOptions(s.config.computation);
  ro.configuration = pipeline::ComputationToml(s.config.computation);
  Running* self = r.get();
  ro.camera_health = [self](const pipeline::DepartureSession&) { return HealthSinceLast(*self); };
  ro.side_camera = r->side.get();
  ro.sync_report = [&tally](const ordered_json& check) { tally.Sync(check); };
  // The departure in progress survives a crash (journal.hpp).
  ro.journal = true;
  ro.preroll_s = s.config.computation.departure.preroll_s;
  r->health_base.resize(r->links.size());
  r->dropped_base.assign(r->links.size(), 0);
  r->recorder = std::make_unique<pipeline::DepartureRecorder>(
      std::move(ro), [&tally, out](const std::string& folder, const pipeline::DepartureSession&) {
        tally.Add(folder);
        if (out == nullptr) return;
        try {
          out->Add(folder);
        } catch (const std::exception& e) {
          // The folder is on disk: the outbox's scan at the next start adds it.
          spdlog::error("outbox: departure {} not recorded yet: {}", folder, e.what());
        }
      });
  r->pipeline = std::make_unique<pipeline::Pipeline>(std::move(setup.streams), setup.options,
                                                     r->recorder.get());
  r->pipeline->Start();
  r->last_frames.assign(r->links.size(), 0);
  return r;
}

void Stop(std::unique_ptr<Running>& r) {
  if (!r) return;
  r->pipeline->RequestStop();
  // The departure in progress is written with the side camera still
  // delivering; it stops after.
  const auto result = r->pipeline->Wait();
  if (r->side) r->side->Stop();
  if (result.sink_errors > 0)
    spdlog::error("{} departure(s) could not be written: {}", result.sink_errors,
                  result.first_sink_error);
  r.reset();
}

std::string Summary(const Running* r, Tally& t, bool in_hours) {
  if (!r) return fmt::format("outside operating hours; {} departures today", t.Today());
  std::string cams;
  for (const auto& l : r->links)
    cams += fmt::format("{}{} {}", cams.empty() ? "" : ", ", l.name,
                        video::ToString(l.source->health().state));
  return fmt::format("{}; {} departures today{}", cams, t.Today(), in_hours ? "" : " (closing)");
}

ordered_json Status(const ServiceSetup& s, Running* r, Tally& t, bool in_hours,
                    const outbox::Outbox* out) {
  ordered_json j;
  j["time_utc"] = FormatUtc(t.clock.Now(), TimeBase::kUnixEpoch);
  j["state"] = r ? "running" : (in_hours ? "starting" : "outside-hours");
  j["config"] = s.config.file;
  ordered_json cams = ordered_json::array();
  if (r) {
    const auto progress = r->pipeline->progress();
    const auto now = Steady::now();
    const double dt = std::chrono::duration<double>(now - r->last_sample).count();
    const std::int64_t mono_now =
        std::chrono::duration_cast<std::chrono::nanoseconds>(now.time_since_epoch()).count();
    for (std::size_t i = 0; i < r->links.size(); ++i) {
      const Link& l = r->links[i];
      const auto h = l.source->health();
      const double fps = dt > 0 ? static_cast<double>(h.frames - r->last_frames[i]) / dt : 0.0;
      r->last_frames[i] = h.frames;
      cams.push_back(
          {{"name", l.name},
           {"role", l.role()},
           {"url", l.source->description()},
           {"state", std::string(video::ToString(h.state))},
           {"fps", fps},
           {"last_frame_age_s", h.last_frame_mono_ns > 0
                                    ? ordered_json(ToSeconds(mono_now - h.last_frame_mono_ns))
                                    : ordered_json(nullptr)},
           {"frames", h.frames},
           {"reconnects", h.losses},
           {"stalls", h.stalls},
           {"frozen", h.frozen},
           {"failed_connects", h.failed_opens},
           {"refused", h.refused},
           {"frames_dropped", Dropped(l, progress)},
           {"bad_frames", Of(l, progress.bad_frames)},
           {"tracker_resets", Of(l, progress.tracker_resets)},
           {"stream_clock", h.stream_clock},
           {"camera_skips", h.camera_skips},
           {"last_error",
            h.last_error.empty() ? ordered_json(nullptr) : ordered_json(h.last_error)}});
    }
    r->last_sample = now;
    const auto ms = [](double v) {
      return std::isnan(v) ? ordered_json(nullptr) : ordered_json(v);
    };
    j["latency_ms"] = {{"p50", ms(progress.latency_p50_ms)},
                       {"p99", ms(progress.latency_p99_ms)},
                       {"samples", progress.latency_samples}};
    j["stages_running"] = progress.stages_running;
    j["stages_total"] = progress.stages_total;
    j["stages_stuck"] = progress.stuck_stages;
    j["fusion_faults"] = progress.fusion_faults;
    j["last_fault"] =
        progress.last_fault.empty() ? ordered_json(nullptr) : ordered_json(progress.last_fault);
  }
  j["cameras"] = cams;
  const int today = t.Today();
  {
    const std::lock_guard lock(t.m);
    j["departures"] = {
        {"today", today},
        {"total", t.total},
        {"last", t.last_folder.empty() ? ordered_json(nullptr) : ordered_json(t.last_folder)}};
    j["synchronisation"] = t.last_sync;
  }
  if (out != nullptr) {
    try {
      j["outbox"] = out->Status();
    } catch (const std::exception& e) {
      j["outbox"] = {{"error", e.what()}};
    }
  } else {
    // Without [outbox] every departure stays where it was written.
    j["outbox"] = {{"kind", "folder"}, {"folder", s.config.data_dir + "/departures"}};
  }
  return j;
}

// The stereo pair is what tracks; a side camera that is down costs only
// its pictures, and is not waited for.
bool AllStreaming(const Running& r) {
  for (const auto& l : r.links)
    if (l.stream >= 0 && l.source->health().state != video::LinkState::kStreaming) return false;
  return true;
}

bool StagesAlive(const Running* r) {
  if (!r) return true;  // outside hours: nothing to be stuck
  const auto p = r->pipeline->progress();
  return p.stages_running == p.stages_total && p.stuck_stages == 0 &&
         !(r->side && r->side->ended());
}

}  // namespace

ServiceClock ServiceClock::Simulated(TimeNs start, double rate) {
  if (!(rate > 0 && std::isfinite(rate)))
    throw ConfigError(fmt::format("simulated clock: rate {} must be > 0", rate));
  ServiceClock c;
  c.start_ = start;
  c.rate_ = rate;
  c.origin_ = Steady::now();
  return c;
}

TimeNs ServiceClock::Now() const {
  if (rate_ <= 0) return NowUtc();
  return start_ +
         FromSeconds(rate_ * std::chrono::duration<double>(Steady::now() - origin_).count());
}

int RunService(const std::string& config_path, const ServiceClock& clock) {
  ServiceSetup setup = LoadServiceSetup(config_path);
  // Each camera has its own tracker thread: OpenCV's own worker pool (TBB)
  // inside them only adds hand-overs and spinning (measured by
  // bench/service_load.sh: README, "The live service under load").
  cv::setNumThreads(0);
  ApplyTimeZone(setup.config.hours);
  files::EnsureWritableDirectory(setup.config.data_dir, "[service] data_dir");
  files::EnsureWritableDirectory(files::ParentDirectory(setup.config.status_file),
                                 "[service] status_file");

  // The signals are taken by this loop only: blocked here before any
  // thread starts, so every thread inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  for (const int s : {SIGTERM, SIGINT, SIGHUP}) sigaddset(&signals, s);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  std::unique_ptr<HealthEndpoint> http;  // its threads too
  if (setup.config.http_port != 0)
    http = std::make_unique<HealthEndpoint>(setup.config.http_address, setup.config.http_port);

  std::uint64_t watchdog_usec = 0;
  const bool watchdog = sd_watchdog_enabled(0, &watchdog_usec) > 0;
  Tally tally(clock);
  CountToday(tally, setup.config.data_dir + "/departures");
  std::unique_ptr<outbox::Outbox> out;
  if (setup.config.outbox) {
    outbox::OutboxOptions o = *setup.config.outbox;
    o.now = [clock] { return clock.Now(); };
    out = std::make_unique<outbox::Outbox>(o, setup.outbox_credentials);
    out->Scan();
    out->Start();
    spdlog::info("outbox: uploading to {} every {} departures", outbox::RedactUrl(o.server.url),
                 o.batch_departures);
  }
  if (clock.simulated())
    spdlog::warn("simulated clock: the operating hours and the day run from {} at {}x",
                 FormatUtc(clock.Now(), TimeBase::kUnixEpoch), clock.rate());
  std::unique_ptr<Running> run;
  bool ready = false;
  std::string last_summary;
  const auto t0 = Steady::now();
  spdlog::info("deptrack {} service: {} cameras, departures to {}/departures", DEPTRACK_VERSION,
               setup.config.cameras.size(), setup.config.data_dir);
  for (;;) {
    const bool in_hours = InOperatingHours(setup.config.hours, clock.Now());
    if (in_hours && !run) {
      spdlog::info("inside operating hours: starting the cameras");
      run = Start(setup, tally, out.get());
    } else if (!in_hours && run) {
      spdlog::info("outside operating hours: stopping (the departure in progress is written)");
      Stop(run);
    }

    // Health, and the systemd protocol.
    const auto status = Status(setup, run.get(), tally, in_hours, out.get());
    if (http) http->Publish(status);
    try {
      files::WriteFileAtomically(setup.config.status_file, status.dump(2) + "\n");
    } catch (const InputError& e) {
      spdlog::warn("status: {}", e.what());
    }
    const bool waited =
        std::chrono::duration<double>(Steady::now() - t0).count() >= setup.config.ready_timeout_s;
    if (!ready && (!run || AllStreaming(*run) || waited)) {
      ready = true;
      sd_notify(0, "READY=1");
    }
    // STATUS= when it says something new: systemd keeps only the last.
    if (std::string summary = Summary(run.get(), tally, in_hours); summary != last_summary) {
      sd_notify(0, ("STATUS=" + summary).c_str());
      last_summary = std::move(summary);
    }
    if (watchdog && StagesAlive(run.get())) sd_notify(0, "WATCHDOG=1");

    // Sleep until the next round or a signal.
    double wait_s = setup.config.status_interval_s;
    if (watchdog) wait_s = std::min(wait_s, static_cast<double>(watchdog_usec) / 2e6);
    timespec ts{};
    ts.tv_sec = static_cast<time_t>(wait_s);
    ts.tv_nsec = static_cast<long>((wait_s - static_cast<double>(ts.tv_sec)) * 1e9);
    const int sig = sigtimedwait(&signals, nullptr, &ts);
    if (sig == SIGTERM || sig == SIGINT) {
      spdlog::info("{}: stopping; the departure in progress is written",
                   sig == SIGTERM ? "SIGTERM" : "SIGINT");
      sd_notify(0, "STOPPING=1");
      Stop(run);
      if (out) out->Stop();  // an upload in progress is abandoned, and retried at the next start
      files::WriteFileAtomically(setup.config.status_file,
                                 Status(setup, nullptr, tally, false, out.get()).dump(2) + "\n");
      return 0;
    }
    if (sig == SIGHUP) {
      sd_notify(0, "RELOADING=1");
      try {
        ServiceSetup next = LoadServiceSetup(config_path);
        if (next.config.http_address != setup.config.http_address ||
            next.config.http_port != setup.config.http_port)
          throw ConfigError(
              fmt::format("{}: [service] http_address/http_port changed: that needs "
                          "a restart",
                          config_path));
        if (next.config.outbox.has_value() != setup.config.outbox.has_value() ||
            (next.config.outbox &&
             (next.config.outbox->server.url != setup.config.outbox->server.url ||
              next.config.outbox->dir != setup.config.outbox->dir)))
          throw ConfigError(fmt::format("{}: [outbox] changed: that needs a restart", config_path));
        if (next.config.hours.time_zone != setup.config.hours.time_zone)
          throw ConfigError(
              fmt::format("{}: [hours] time_zone changed from \"{}\" to \"{}\": "
                          "that needs a restart",
                          config_path, setup.config.hours.time_zone, next.config.hours.time_zone));
        Stop(run);  // started again with the new configuration on the next round
        setup = std::move(next);
        spdlog::info("SIGHUP: configuration {} reloaded", config_path);
      } catch (const std::exception& e) {
        spdlog::error("SIGHUP: the new configuration is refused, the old one kept: {}", e.what());
      }
      sd_notify(0, "READY=1");
    }
  }
}

}  // namespace deptrack::service
