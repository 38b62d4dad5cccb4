#pragma once
// Invariants every CSV reader's result keeps, whatever the input.
#include <cmath>
#include <string>
#include <vector>

#include "deptrack/core/error.hpp"
#include "deptrack/io/tracks.hpp"
#include "fuzz_target.hpp"

namespace deptrack::fuzz {

inline void CheckDiagnostics(const std::vector<Diagnostic>& rejected, const std::string& source) {
  for (const auto& d : rejected) {
    DEPTRACK_FUZZ_CHECK(d.file == source);
    DEPTRACK_FUZZ_CHECK(d.line >= 1);
    DEPTRACK_FUZZ_CHECK(!d.message.empty());
  }
}

inline void CheckTrack(const io::Track2d& track) {
  for (size_t i = 0; i < track.obs.size(); ++i) {
    const auto& o = track.obs[i];
    DEPTRACK_FUZZ_CHECK(std::abs(o.px.x()) <= io::kMaxAbsPixel);
    DEPTRACK_FUZZ_CHECK(std::abs(o.px.y()) <= io::kMaxAbsPixel);
    DEPTRACK_FUZZ_CHECK(o.area_px >= 0 && o.area_px <= io::kMaxAreaPx);
    DEPTRACK_FUZZ_CHECK(o.bbox.width >= 0 && o.bbox.height >= 0);
    if (i > 0) DEPTRACK_FUZZ_CHECK(track.obs[i - 1].t < o.t);
  }
}

}  // namespace deptrack::fuzz
