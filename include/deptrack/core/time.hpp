#pragma once
// Time stamps are integer nanoseconds, UTC. A stamp parsed from a full date
// counts from 1970-01-01T00:00:00Z; a stamp parsed from a bare time of day
// (the dissertation's CSVs carry no date) counts from midnight UTC of an
// unstated day. The two kinds must not be mixed within one computation; every
// reader reports which kind a file holds (TimeBase).
//
// Representable range. An int64 of nanoseconds spans 1677-09-21 to
// 2262-04-11; ParseUtc accepts full dates only in the years 1970..2199
// (kMinUnixNs..kMaxUnixNs), which leaves more than 60 years of margin for
// offsets and differences, so no arithmetic on parsed stamps can wrap. A
// date outside that range is rejected with a reason, never wrapped (2300 does
// not become 1716). Seconds from users (clock offsets, gaps, durations) go
// through FromSecondsChecked / FromSecondsOrThrow, which refuse anything
// beyond ±kMaxAbsSeconds or not finite.
//
// Leap seconds. "23:59:60[.f]" is accepted only on a date that ended in a
// positive leap second (IERS Bulletin C; the list is in time.cpp). Like POSIX
// time, the leap second maps onto the first second of the next day, so a
// reader sees it as the same instant as the following 00:00:00[.f]. On a
// bare time of day second 60 is rejected: with no date it cannot be checked,
// leap seconds happened on only 27 days (none since 2016-12-31), and a "60"
// in a logged time of day is far more often a corrupted cell than a leap
// second.

#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <string_view>

namespace deptrack {

using TimeNs = std::int64_t;
inline constexpr TimeNs kNsPerSecond = 1'000'000'000;
inline constexpr TimeNs kNsPerDay = 86'400 * kNsPerSecond;

// Full dates ParseUtc accepts: 1970-01-01T00:00:00Z .. 2199-12-31T23:59:59.999999999Z.
inline constexpr int kMinYear = 1970;
inline constexpr int kMaxYear = 2199;
inline constexpr TimeNs kMinUnixNs = 0;
inline constexpr TimeNs kMaxUnixNs = 84'006 * kNsPerDay - 1;  // 84006 days 1970-01-01..2200-01-01

// The largest |seconds| FromSecondsChecked accepts (about 285 years).
inline constexpr double kMaxAbsSeconds = 9.0e9;

enum class TimeBase { kUnixEpoch, kTimeOfDay };

inline double ToSeconds(TimeNs t) { return static_cast<double>(t) * 1e-9; }

// Seconds → nanoseconds, rounded to nearest; nullopt when s is not finite or
// |s| > kMaxAbsSeconds. Use it wherever seconds come from a user or a file.
inline std::optional<TimeNs> FromSecondsChecked(double s) {
  if (!(s >= -kMaxAbsSeconds && s <= kMaxAbsSeconds)) return std::nullopt;  // also NaN
  return static_cast<TimeNs>(s * 1e9 + (s >= 0 ? 0.5 : -0.5));
}

// As FromSecondsChecked, but throws InputError "<what>: <s> s is outside ..."
// (defined in time.cpp).
TimeNs FromSecondsOrThrow(double s, std::string_view what);

// For values the program computed itself. Never undefined behaviour: beyond
// ±kMaxAbsSeconds it saturates at the int64 limits, NaN gives 0.
inline TimeNs FromSeconds(double s) {
  if (const auto t = FromSecondsChecked(s)) return *t;
  if (s > 0) return std::numeric_limits<TimeNs>::max();
  if (s < 0) return std::numeric_limits<TimeNs>::min();
  return 0;
}

struct ParsedTime {
  TimeNs t = 0;
  TimeBase base = TimeBase::kUnixEpoch;
};

// Accepts "YYYY-MM-DDTHH:MM:SS[.f...][Z]" (also with a space instead of 'T'),
// "HH:MM:SS[.f...]" and "HHMMSS[.f...]" (fraction digits beyond 9 are
// truncated). Returns nullopt for anything else, including a spreadsheet day
// fraction such as "0.4786", out-of-range fields (hour 24, minute 60, ...),
// a year outside kMinYear..kMaxYear and a leap second on a day without one;
// `why`, when given, then receives the reason in words.
std::optional<ParsedTime> ParseUtc(std::string_view text, std::string* why = nullptr);

// True when the UTC day y-m-d ended with a positive leap second (23:59:60).
bool HasLeapSecond(int year, int month, int day);

// "2013-07-26T11:29:13.200000000Z" for kUnixEpoch; "11:29:13.200000000" for
// kTimeOfDay. Nanosecond precision, so Format → Parse is exact within the
// accepted range. Every int64 formats without overflow (years 1677..2262;
// ParseUtc rejects those outside its range rather than wrapping them).
std::string FormatUtc(TimeNs t, TimeBase base);

// The system clock now, as a kUnixEpoch stamp (for provenance records; the
// pipeline takes its clock through an interface).
TimeNs NowUtc();

}  // namespace deptrack
