// 2-D track CSV → io::ParseTrack2dCsv.
#include "csv_checks.hpp"

DEPTRACK_FUZZ_TARGET(track2d_csv) {
  const auto r = deptrack::io::ParseTrack2dCsv(text, "fuzz.csv", "master");
  deptrack::fuzz::CheckDiagnostics(r.rejected, "fuzz.csv");
  deptrack::fuzz::CheckTrack(r.value);
}
