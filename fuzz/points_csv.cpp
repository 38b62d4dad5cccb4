// Points CSV (triangulate) and fused track CSV (replay) → analysis::ParsePointsCsv.
#include "csv_checks.hpp"
#include "deptrack/analysis/evaluate.hpp"

namespace {
void Check(const deptrack::io::ReadResult<deptrack::analysis::PointTrack>& r) {
  using namespace deptrack;
  fuzz::CheckDiagnostics(r.rejected, "fuzz.csv");
  for (const auto& p : r.value.points) {
    DEPTRACK_FUZZ_CHECK(p.p_enu_m.allFinite());
    DEPTRACK_FUZZ_CHECK(p.p_enu_m.cwiseAbs().maxCoeff() <= io::kMaxAbsEnuM);
  }
}
}  // namespace

DEPTRACK_FUZZ_TARGET(points_csv) {
  try {
    Check(deptrack::analysis::ParsePointsCsv(text, "fuzz.csv", false));
  } catch (const deptrack::InputError&) {
  }
  Check(deptrack::analysis::ParsePointsCsv(text, "fuzz.csv", true));
}
