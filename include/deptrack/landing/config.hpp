#pragma once
// The landing simulation's configuration file (config/landing.toml): the
// airport lighting, the camera, the approach, the sensors and the filters.
// Every key is optional (defaults: the report's scenario); an unknown key,
// a wrong type or a value out of range is a ConfigError naming the file,
// line and key.

#include <string>

#include "deptrack/landing/evaluate.hpp"

namespace deptrack::landing {

Scenario ScenarioFromToml(const std::string& text, const std::string& source_name);
Scenario LoadScenario(const std::string& path);

// Range checks of everything a Scenario holds; `source` prefixes messages.
void ValidateScenario(const Scenario& s, const std::string& source);

}  // namespace deptrack::landing
