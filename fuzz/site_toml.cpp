// Site file (TOML) → site::SiteFromToml.
#include "deptrack/site/site.hpp"
#include "fuzz_target.hpp"

DEPTRACK_FUZZ_TARGET(site_toml) {
  const auto site = deptrack::site::SiteFromToml(text, "fuzz.toml");
  DEPTRACK_FUZZ_CHECK(!site.points.empty());
  // A site that loaded is valid: its frames can be built.
  (void)site.Frame();
  (void)site.Runway();
}
