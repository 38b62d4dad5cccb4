// Video timestamp sidecar → video::ParseFrameStamps.
#include "csv_checks.hpp"
#include "deptrack/video/stamps.hpp"

DEPTRACK_FUZZ_TARGET(stamps_csv) {
  using namespace deptrack;
  TimeBase base{};
  const auto r = video::ParseFrameStamps(text, "fuzz.stamps.csv", &base);
  fuzz::CheckDiagnostics(r.rejected, "fuzz.stamps.csv");
  for (size_t i = 1; i < r.value.size(); ++i) {
    DEPTRACK_FUZZ_CHECK(r.value[i - 1].frame < r.value[i].frame);
    DEPTRACK_FUZZ_CHECK(r.value[i - 1].utc < r.value[i].utc);
    DEPTRACK_FUZZ_CHECK(r.value[i].utc - r.value[i - 1].utc <= video::kMaxStampGap);
  }
}
