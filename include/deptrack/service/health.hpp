#pragma once
// The service's health, as the status file holds it (JSON) and as
// Prometheus text, and the small HTTP endpoint that serves both:
//
//   GET /status    the status JSON (the same document as the status file)
//   GET /metrics   Prometheus text exposition format 0.0.4
//
// The endpoint serves the last snapshot the service's main loop published:
// a scrape never touches the pipeline, so a slow or hostile client cannot
// stall a camera.

#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

namespace deptrack::service {

// The status JSON as Prometheus text: per camera (label camera="name") its
// fps, last-frame age, up (1 while streaming), and counters of frames,
// reconnects, stalls, frozen pictures, refused streams and queue drops;
// departures today and in all, outbox backlog, stages running. Keys the
// document lacks are left out, never made up.
std::string PrometheusText(const nlohmann::ordered_json& status);

class HealthEndpoint {
 public:
  // Listens on address:port (port 0: any free port); throws InputError
  // naming the address when it cannot.
  HealthEndpoint(const std::string& address, int port);
  ~HealthEndpoint();
  HealthEndpoint(const HealthEndpoint&) = delete;
  HealthEndpoint& operator=(const HealthEndpoint&) = delete;

  int port() const { return port_; }
  void Publish(const nlohmann::ordered_json& status);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int port_ = 0;
  std::thread thread_;
};

}  // namespace deptrack::service
