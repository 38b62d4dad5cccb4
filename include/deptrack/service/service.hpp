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

#include <string>

namespace deptrack::service {

// Runs until SIGTERM or SIGINT; returns the exit code (0). Throws
// ConfigError for a bad configuration at start-up (exit 78), InputError
// when the data folder cannot be written.
int RunService(const std::string& config_path);

}  // namespace deptrack::service
