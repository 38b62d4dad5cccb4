// Dissertation Appendix-C CSV → io::ParseDissertationCsv.
#include "csv_checks.hpp"

DEPTRACK_FUZZ_TARGET(dissertation_csv) {
  const auto r = deptrack::io::ParseDissertationCsv(text, "fuzz.csv");
  deptrack::fuzz::CheckDiagnostics(r.rejected, "fuzz.csv");
  deptrack::fuzz::CheckTrack(r.value.master);
  deptrack::fuzz::CheckTrack(r.value.remote);
  DEPTRACK_FUZZ_CHECK(r.value.master.obs.size() == r.value.remote.obs.size());
}
