#pragma once
// Process-wide logging set-up. deptrack logs through spdlog (to stderr, in
// its own format); Ceres logs through glog. InitLogging() routes every glog
// message into spdlog so that a user sees one log format only:
//
//   glog INFO    → spdlog debug   (Ceres's routine solver chatter)
//   glog WARNING → spdlog warn
//   glog ERROR   → spdlog error
//   glog FATAL   → spdlog critical (glog then aborts as it always does)
//
// glog itself writes nothing: neither to stderr nor to log files. Each
// forwarded message is prefixed with "ceres: " (glog's only user in
// deptrack) and, from debug level on, the glog source file and line.
//
// Messages are sent to whatever spdlog::default_logger() is when they are
// logged, so the order of InitLogging() and setting the default logger does
// not matter. Messages logged through glog before InitLogging() still go to
// glog's own stderr output: call it first thing in main().

namespace deptrack {

// Initialises glog once (idempotent, thread-safe: later and concurrent calls
// return after the first has finished and do nothing). `program_name` is
// glog's argv[0]; its pointer must stay valid for the life of the process
// (a string literal or argv[0]).
void InitLogging(const char* program_name = "deptrack");

// True once InitLogging() has run.
bool LoggingInitialised();

// The spdlog level a glog severity (0 INFO, 1 WARNING, 2 ERROR, 3 FATAL) is
// forwarded at, as spdlog::level::level_enum's integer value. Exposed for
// tests.
int SpdlogLevelForGlogSeverity(int glog_severity);

}  // namespace deptrack
