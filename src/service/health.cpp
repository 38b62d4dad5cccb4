#include "deptrack/service/health.hpp"

#include <fmt/format.h>
#include <httplib.h>
#include <prometheus/metric_family.h>
#include <prometheus/text_serializer.h>
#include <spdlog/spdlog.h>
#include <sys/socket.h>

#include <sstream>

#include "deptrack/core/error.hpp"

namespace deptrack::service {
namespace {

using nlohmann::ordered_json;
using prometheus::ClientMetric;
using prometheus::MetricFamily;
using prometheus::MetricType;

// A number from the document, or nothing (null or absent: the metric is
// left out rather than shown as 0).
std::optional<double> Number(const ordered_json& j, const char* key) {
  const auto it = j.find(key);
  if (it == j.end() || !it->is_number()) return std::nullopt;
  return it->get<double>();
}

ClientMetric Sample(MetricType type, double value, std::vector<ClientMetric::Label> labels) {
  ClientMetric m;
  m.label = std::move(labels);
  if (type == MetricType::Counter)
    m.counter.value = value;
  else
    m.gauge.value = value;
  return m;
}

}  // namespace

std::string PrometheusText(const ordered_json& status) {
  std::vector<MetricFamily> families;
  const auto family = [&](std::string name, std::string help, MetricType type) -> MetricFamily& {
    families.push_back({"deptrack_" + std::move(name), std::move(help), type, {}});
    return families.back();
  };
  const auto single = [&](std::string name, std::string help, MetricType type,
                          std::optional<double> value) {
    if (value)
      family(std::move(name), std::move(help), type).metric.push_back(Sample(type, *value, {}));
  };

  struct CameraMetric {
    const char* key;  // in the status document's camera entry
    const char* name;
    const char* help;
    MetricType type;
  };
  static const CameraMetric kCamera[] = {
      {"fps", "camera_fps", "Frames per second delivered over the last status interval",
       MetricType::Gauge},
      {"last_frame_age_s", "camera_last_frame_age_seconds", "Seconds since the camera's last frame",
       MetricType::Gauge},
      {"frames", "camera_frames_total", "Frames delivered", MetricType::Counter},
      {"reconnects", "camera_reconnects_total", "Times the stream was lost and reconnected",
       MetricType::Counter},
      {"stalls", "camera_stalls_total", "Streams that stopped delivering without closing",
       MetricType::Counter},
      {"frozen", "camera_frozen_total", "Frozen pictures (identical images or a stuck stamp)",
       MetricType::Counter},
      {"failed_connects", "camera_failed_connects_total", "Connection attempts that failed",
       MetricType::Counter},
      {"refused", "camera_refused_total", "Streams refused (wrong image size)",
       MetricType::Counter},
      {"frames_dropped", "camera_frames_dropped_total",
       "Frames dropped because the tracker's queue was full", MetricType::Counter},
      {"bad_frames", "camera_bad_frames_total",
       "Frames skipped: another size or type than the camera's, or out of order",
       MetricType::Counter},
      {"tracker_resets", "camera_tracker_resets_total",
       "Tracker exceptions: the camera's tracks were reset", MetricType::Counter},
  };
  const auto cams = status.find("cameras");
  if (cams != status.end() && cams->is_array() && !cams->empty()) {
    MetricFamily& up = family("camera_up", "1 while the camera is streaming", MetricType::Gauge);
    for (const auto& c : *cams)
      up.metric.push_back(Sample(MetricType::Gauge, c.value("state", "") == "streaming" ? 1 : 0,
                                 {{"camera", c.value("name", "")}}));
    for (const auto& m : kCamera) {
      MetricFamily f{std::string("deptrack_") + m.name, m.help, m.type, {}};
      for (const auto& c : *cams)
        if (const auto v = Number(c, m.key))
          f.metric.push_back(Sample(m.type, *v, {{"camera", c.value("name", "")}}));
      if (!f.metric.empty()) families.push_back(std::move(f));
    }
  }
  if (const auto d = status.find("departures"); d != status.end() && d->is_object()) {
    single("departures_today", "Departures recorded today (local day)", MetricType::Gauge,
           Number(*d, "today"));
    single("departures_total", "Departures recorded since the service started", MetricType::Counter,
           Number(*d, "total"));
  }
  if (const auto o = status.find("outbox"); o != status.end() && o->is_object()) {
    if (const auto b = o->find("backlog"); b != o->end() && b->is_object()) {
      single("outbox_departures_pending", "Departures recorded and not yet zipped",
             MetricType::Gauge, Number(*b, "departures_pending"));
      single("outbox_archives_ready", "Archives zipped and not yet confirmed on the server",
             MetricType::Gauge, Number(*b, "archives_ready"));
      single("outbox_bytes_ready", "Bytes of the archives waiting to be uploaded",
             MetricType::Gauge, Number(*b, "bytes_ready"));
    }
    if (const auto u = o->find("uploaded"); u != o->end() && u->is_object())
      single("outbox_uploaded_archives_total", "Archives confirmed on the server",
             MetricType::Counter, Number(*u, "archives"));
  }
  if (const auto l = status.find("latency_ms"); l != status.end() && l->is_object()) {
    MetricFamily f{"deptrack_state_latency_seconds",
                   "From a frame's arrival to the 3-D state it made, over the last 4096 states",
                   MetricType::Gauge,
                   {}};
    for (const auto& [key, q] : {std::pair{"p50", "0.5"}, std::pair{"p99", "0.99"}})
      if (const auto v = Number(*l, key))
        f.metric.push_back(Sample(MetricType::Gauge, *v / 1e3, {{"quantile", q}}));
    if (!f.metric.empty()) families.push_back(std::move(f));
  }
  single("stages_running", "Pipeline stages whose thread is running", MetricType::Gauge,
         Number(status, "stages_running"));
  single("stages_total", "Pipeline stages", MetricType::Gauge, Number(status, "stages_total"));
  single("stages_stuck", "Pipeline stages busy on one item for too long (the watchdog is not fed)",
         MetricType::Gauge, Number(status, "stages_stuck"));
  single("fusion_faults_total", "Fusion exceptions (each closed the departure in progress)",
         MetricType::Counter, Number(status, "fusion_faults"));
  single("running", "1 while the cameras are being tracked (inside operating hours)",
         MetricType::Gauge, status.value("state", "") == "running" ? 1.0 : 0.0);

  std::ostringstream out;
  prometheus::TextSerializer().Serialize(out, families);
  return out.str();
}

struct HealthEndpoint::Impl {
  httplib::Server server;
  std::mutex m;
  std::string json = "{}\n";
  std::string metrics;
};

HealthEndpoint::HealthEndpoint(const std::string& address, int port)
    : impl_(std::make_unique<Impl>()) {
  auto& s = impl_->server;
  // Two workers are plenty for a scraper and a person; short timeouts so a
  // client that connects and says nothing holds a worker for a second only.
  s.new_task_queue = [] { return new httplib::ThreadPool(2); };
  s.set_read_timeout(1, 0);
  s.set_write_timeout(1, 0);
  s.set_keep_alive_max_count(10);
  s.set_keep_alive_timeout(1);
  s.set_payload_max_length(64 * 1024);
  // SO_REUSEADDR only: cpp-httplib's default also sets SO_REUSEPORT, with
  // which a second service on the same port would listen beside the first
  // without a word and get half the scrapes.
  s.set_socket_options([](int sock) {
    const int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  Impl* impl = impl_.get();
  s.Get("/status", [impl](const httplib::Request&, httplib::Response& res) {
    const std::lock_guard lock(impl->m);
    res.set_content(impl->json, "application/json");
  });
  s.Get("/metrics", [impl](const httplib::Request&, httplib::Response& res) {
    const std::lock_guard lock(impl->m);
    res.set_content(impl->metrics, "text/plain; version=0.0.4; charset=utf-8");
  });
  s.Get("/", [](const httplib::Request&, httplib::Response& res) {
    res.set_content("deptrack: GET /status (JSON), GET /metrics (Prometheus)\n", "text/plain");
  });
  if (port == 0) {
    port_ = s.bind_to_any_port(address);
  } else {
    port_ = s.bind_to_port(address, port) ? port : -1;
  }
  if (port_ <= 0)
    throw InputError(fmt::format(
        "[service] http_address/http_port: cannot listen on {}:{} (address in use, or not one "
        "of this machine's?)",
        address, port));
  thread_ = std::thread([this] { impl_->server.listen_after_bind(); });
  spdlog::info("health endpoint on http://{}:{}/status and /metrics", address, port_);
}

HealthEndpoint::~HealthEndpoint() {
  impl_->server.stop();
  if (thread_.joinable()) thread_.join();
}

void HealthEndpoint::Publish(const ordered_json& status) {
  std::string json = status.dump(2) + "\n";
  std::string metrics = PrometheusText(status);
  const std::lock_guard lock(impl_->m);
  impl_->json = std::move(json);
  impl_->metrics = std::move(metrics);
}

}  // namespace deptrack::service
