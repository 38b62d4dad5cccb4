// GPS truth CSV → io::ParseTruthCsv (without and with a geoid separation).
#include "csv_checks.hpp"

namespace {
void Check(const deptrack::io::ReadResult<deptrack::io::TruthTrack>& r) {
  using namespace deptrack;
  fuzz::CheckDiagnostics(r.rejected, "fuzz.csv");
  for (size_t i = 0; i < r.value.samples.size(); ++i) {
    const auto& s = r.value.samples[i];
    DEPTRACK_FUZZ_CHECK(std::abs(s.lla.lat_deg) <= 90.0);
    DEPTRACK_FUZZ_CHECK(std::abs(s.lla.lon_deg) <= 180.0);
    DEPTRACK_FUZZ_CHECK(s.lla.h_ellipsoid_m >= io::kMinHeightM &&
                        s.lla.h_ellipsoid_m <= io::kMaxHeightM);
    if (i > 0) DEPTRACK_FUZZ_CHECK(r.value.samples[i - 1].t < s.t);
  }
}
}  // namespace

DEPTRACK_FUZZ_TARGET(truth_csv) {
  try {
    Check(deptrack::io::ParseTruthCsv(text, "fuzz.csv", std::nullopt));
  } catch (const deptrack::InputError&) {
  }
  Check(deptrack::io::ParseTruthCsv(text, "fuzz.csv", -27.0));
}
