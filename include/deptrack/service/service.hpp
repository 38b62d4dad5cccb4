#pragma once
// The live service (`deptrack run --config FILE`): the cameras of the
// configuration as live sources, the pipeline, and every departure recorded
// as a folder under <data_dir>/departures/ (the outbox hand-off: until the
// upload outbox exists, the folders are only kept there).
//
//  - Operating hours: the pipeline runs inside the daily window and is
//    stopped (the departure in progress written) outside it.
//  - SIGTERM / SIGINT: the departure in progress is closed and written,
//    then the service exits 0. SIGHUP: the configuration is read again; a
//    bad one is refused (logged) and the old one kept; a good one replaces
//    it (the pipeline restarts). A change of time zone needs a restart.
//  - systemd (libsystemd, when NOTIFY_SOCKET is set): READY=1 once every
//    camera delivers (or after ready_timeout_s, whatever they do), STATUS=
//    a one-line summary, WATCHDOG=1 from the main loop only while every
//    pipeline stage runs, STOPPING=1 / RELOADING=1.
//  - Health: <status_file> (JSON, replaced atomically every
//    status_interval_s): per camera state, fps, last-frame age, reconnects,
//    stalls, frozen pictures, failed connects, frames dropped; departures
//    today and in all; the last departure's folder.

#include <chrono>
#include <string>

#include "deptrack/core/time.hpp"

namespace deptrack::service {

// The calendar the service runs by: the operating hours, the day the
// departures are counted in, the status's time. The real clock, or (for
// tests and demonstrations: `deptrack run --clock-start UTC --clock-rate R`)
// a simulated one that starts at a given instant and runs R times as fast,
// so that a test sees the window open and close in seconds. The cameras'
// stamps, and so the departures' times, are always the cameras' own.
class ServiceClock {
 public:
  static ServiceClock Real() { return ServiceClock(); }
  // Throws ConfigError unless rate > 0 and finite.
  static ServiceClock Simulated(TimeNs start, double rate);
  TimeNs Now() const;
  bool simulated() const { return rate_ > 0; }
  double rate() const { return rate_; }

 private:
  ServiceClock() = default;
  TimeNs start_ = 0;
  double rate_ = 0;  // 0: real
  std::chrono::steady_clock::time_point origin_;
};

// Runs until SIGTERM or SIGINT; returns the exit code (0). Throws
// ConfigError for a bad configuration at start-up (exit 78), InputError
// when the data folder cannot be written.
int RunService(const std::string& config_path, const ServiceClock& clock = ServiceClock::Real());

}  // namespace deptrack::service
