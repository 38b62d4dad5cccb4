#pragma once
// Small numeric helpers the library's files share (private to the library).

#include <cmath>
#include <numbers>

namespace deptrack {

inline constexpr double kRadPerDeg = std::numbers::pi / 180.0;

// A finite number above zero (what most options' ranges start with).
inline bool PositiveFinite(double v) { return v > 0 && std::isfinite(v); }

}  // namespace deptrack
