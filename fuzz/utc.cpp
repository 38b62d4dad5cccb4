// Time stamps → ParseUtc; what parses must format and parse back exactly.
#include "deptrack/core/time.hpp"
#include "fuzz_target.hpp"

DEPTRACK_FUZZ_TARGET(utc) {
  using namespace deptrack;
  std::string why;
  const auto t = ParseUtc(text, &why);
  if (!t) return;
  if (t->base == TimeBase::kUnixEpoch) {
    DEPTRACK_FUZZ_CHECK(t->t >= kMinUnixNs && t->t <= kMaxUnixNs + kNsPerSecond);
  } else {
    DEPTRACK_FUZZ_CHECK(t->t >= 0 && t->t < kNsPerDay);
  }
  const auto back = ParseUtc(FormatUtc(t->t, t->base));
  DEPTRACK_FUZZ_CHECK(back && back->t == t->t && back->base == t->base);
}
