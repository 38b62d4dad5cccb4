#pragma once
// JSON helpers shared by the writers of deptrack's JSON files.
#include <cmath>
#include <nlohmann/json.hpp>

namespace deptrack::json {

// A number, or null where it is not finite (JSON has no NaN or infinity).
inline nlohmann::ordered_json Number(double v) {
  return std::isfinite(v) ? nlohmann::ordered_json(v) : nlohmann::ordered_json(nullptr);
}

}  // namespace deptrack::json
