// Tracker options file (TOML, [tracker] table) → track::TrackerOptionsFromText.
#include "deptrack/track/tracker.hpp"
#include "fuzz_target.hpp"

DEPTRACK_FUZZ_TARGET(tracker_toml) {
  const auto options = deptrack::track::TrackerOptionsFromText(text, "fuzz.toml");
  // Whatever loaded passed Validate().
  DEPTRACK_FUZZ_CHECK(options.Validate().empty());
}
