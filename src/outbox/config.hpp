#pragma once
// The [outbox] table of a configuration file (private to the library: the
// service's configuration and `deptrack outbox` read it).

#include <toml++/toml.h>

#include <string>

#include "deptrack/outbox/outbox.hpp"

namespace deptrack::outbox {

// Reads [outbox] into options (checked by CheckOptions too). Relative paths
// are relative to the file's folder; `data_dir` (the service's, may be
// empty) gives the defaults departures = <data_dir>/departures and dir =
// <data_dir>/outbox. Every key's value in effect goes to `echo`. Throws
// ConfigError naming the file, line and key.
OutboxOptions ReadOutboxTable(const toml::table& table, const std::string& file,
                              const std::string& data_dir, toml::table& echo);

}  // namespace deptrack::outbox
