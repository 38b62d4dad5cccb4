// `deptrack outbox status|list|flush --config FILE`: the outbox on the box,
// for an operator (outbox/outbox.hpp). The configuration is the service's
// (or any file with an [outbox] table).
#include <fmt/core.h>

#include "app/command.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/outbox/outbox.hpp"

namespace deptrack::app {
namespace {

struct OutboxArgs {
  std::string action;
  std::string config = "/etc/deptrack/deptrack.toml";
  std::string departures;  // overrides [outbox] departures (e.g. a replay's output)
  std::string dir;         // overrides [outbox] dir
  bool json = false;
};

int Flush(const outbox::OutboxOptions& o) {
  std::unique_ptr<outbox::Outbox> box;
  try {
    box = std::make_unique<outbox::Outbox>(o, outbox::ReadCredentials(o.server.credentials_file));
  } catch (const ConfigError& e) {
    if (std::string(e.what()).find("is in use by process") == std::string::npos) throw;
    // The service holds it: it flushes on its own within a second.
    outbox::RequestFlush(o);
    fmt::print("{}; asked it to flush now\n", e.what());
    return kExitOk;
  }
  const int added = box->Scan();
  const int confirmed = box->Step(true);
  const auto status = box->Status();
  fmt::print(
      "added {} departure(s); {} archive(s) confirmed now; {} ready, {} departure(s) pending\n",
      added, confirmed, status["backlog"]["archives_ready"].get<std::int64_t>(),
      status["backlog"]["departures_pending"].get<std::int64_t>());
  if (status["backlog"]["archives_ready"].get<std::int64_t>() > 0) {
    fmt::print("last error: {}\n", status["last_error"].is_string()
                                       ? status["last_error"].get<std::string>()
                                       : std::string("none"));
    return kExitFailure;
  }
  return kExitOk;
}

const bool kRegistered = RegisterCommand(
    "outbox", "The outbox: status, list, or flush (zip and upload now)", [](CLI::App& sub) {
      auto o = std::make_shared<OutboxArgs>();
      sub.add_option("action", o->action, "status | list | flush")
          ->required()
          ->check(CLI::IsMember({"status", "list", "flush"}));
      sub.add_option("--config", o->config, "Configuration with an [outbox] table")
          ->capture_default_str();
      sub.add_option("--departures", o->departures,
                     "Departures folder instead of [outbox] departures (a replay's departures/)");
      sub.add_option("--dir", o->dir, "Outbox folder instead of [outbox] dir");
      sub.add_flag("--json", o->json, "status and list as JSON");
      return [o] {
        outbox::OutboxOptions opts = outbox::LoadOutboxOptions(o->config);
        if (!o->departures.empty()) opts.departures_dir = o->departures;
        if (!o->dir.empty()) opts.dir = o->dir;
        if (o->action == "flush") return Flush(opts);
        if (o->action == "status") {
          const auto j = outbox::ReadStatus(opts);
          if (o->json) {
            fmt::print("{}\n", j.dump(2));
          } else {
            const auto& b = j["backlog"];
            fmt::print("server: {}\n", j["url"].get<std::string>());
            fmt::print(
                "waiting: {} departure(s) to zip, {} archive(s) ({} bytes) to upload, {} failed\n",
                b["departures_pending"].get<std::int64_t>(),
                b["archives_ready"].get<std::int64_t>(), b["bytes_ready"].get<std::int64_t>(),
                b["departures_failed"].get<std::int64_t>());
            fmt::print("uploaded: {} archive(s), {} departure(s)\n",
                       j["uploaded"]["archives"].get<std::int64_t>(),
                       j["uploaded"]["departures"].get<std::int64_t>());
            const auto text = [](const nlohmann::ordered_json& v) {
              return v.is_string() ? v.get<std::string>() : std::string("never");
            };
            fmt::print("last success: {}\n", text(j["last_success_utc"]));
            fmt::print("last error: {} {}\n", text(j["last_error_utc"]),
                       j["last_error"].is_string() ? j["last_error"].get<std::string>() : "");
            fmt::print("held on disk: {} bytes\n", j["disk"]["held_bytes"].get<std::int64_t>());
          }
          return kExitOk;
        }
        const auto list = outbox::ListState(opts);
        if (o->json) {
          fmt::print("{}\n", list.dump(2));
          return kExitOk;
        }
        for (const auto& a : list["archives"])
          fmt::print("archive {} {} {} departures {} bytes attempts {} {}\n",
                     a["name"].get<std::string>(), a["state"].get<std::string>(),
                     a["departures"].get<int>(), a["bytes"].get<std::int64_t>(),
                     a["attempts"].get<int>(), a["last_error"].get<std::string>());
        for (const auto& d : list["departures"])
          fmt::print("departure {} {} {} {}\n", d["name"].get<std::string>(),
                     d["state"].get<std::string>(), d["archive"].get<std::string>(),
                     d["error"].get<std::string>());
        return kExitOk;
      };
    });

}  // namespace
}  // namespace deptrack::app
