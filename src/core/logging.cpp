// glog → spdlog: a google::LogSink that forwards every glog message to the
// default spdlog logger, and the one-time glog initialisation.
#include "deptrack/core/logging.hpp"

#include <glog/logging.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <mutex>
#include <string_view>

namespace deptrack {
namespace {

spdlog::level::level_enum LevelFor(google::LogSeverity severity) {
  switch (severity) {
    case google::GLOG_INFO:
      return spdlog::level::debug;
    case google::GLOG_WARNING:
      return spdlog::level::warn;
    case google::GLOG_ERROR:
      return spdlog::level::err;
    default:
      return spdlog::level::critical;
  }
}

// Called by glog with its logging mutexes held, from whichever thread logged:
// must not use LOG() or CHECK(); spdlog's loggers are thread-safe.
class SpdlogSink final : public google::LogSink {
 public:
  void send(google::LogSeverity severity, const char* /*full_filename*/, const char* base_filename,
            int line, const google::LogMessageTime& /*time*/, const char* message,
            size_t message_len) override {
    spdlog::logger* logger = spdlog::default_logger_raw();
    if (logger == nullptr) return;
    const spdlog::level::level_enum level = LevelFor(severity);
    if (!logger->should_log(level)) return;
    std::string_view text(message, message_len);
    while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.remove_suffix(1);
    if (logger->should_log(spdlog::level::debug)) {
      logger->log(level, "ceres: {} ({}:{})", text, base_filename ? base_filename : "?", line);
    } else {
      logger->log(level, "ceres: {}", text);
    }
  }
};

std::once_flag g_once;
std::atomic<bool> g_initialised{false};

}  // namespace

int SpdlogLevelForGlogSeverity(int glog_severity) {
  return static_cast<int>(LevelFor(static_cast<google::LogSeverity>(glog_severity)));
}

void InitLogging(const char* program_name) {
  std::call_once(g_once, [program_name] {
    // Nothing from glog itself: no log files, nothing on stderr (the
    // threshold above FATAL), no "log to stderr" mode; only the sink.
    FLAGS_logtostderr = false;
    FLAGS_alsologtostderr = false;
    FLAGS_logtostdout = false;
    FLAGS_minloglevel = google::GLOG_INFO;  // let the sink see INFO; spdlog filters
    if (!google::IsGoogleLoggingInitialized()) google::InitGoogleLogging(program_name);
    google::SetStderrLogging(google::NUM_SEVERITIES);
    for (int s = google::GLOG_INFO; s < google::NUM_SEVERITIES; ++s) {
      google::SetLogDestination(static_cast<google::LogSeverity>(s), "");
    }
    // Never destroyed: glog may log from other threads during exit.
    static SpdlogSink* const sink = new SpdlogSink;
    google::AddLogSink(sink);
    g_initialised.store(true, std::memory_order_release);
  });
}

bool LoggingInitialised() { return g_initialised.load(std::memory_order_acquire); }

}  // namespace deptrack
