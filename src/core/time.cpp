#include "deptrack/core/time.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <chrono>

#include "deptrack/core/error.hpp"

namespace deptrack {
namespace {

static_assert(
    std::chrono::sys_days{std::chrono::year{kMaxYear + 1} / 1 / 1}.time_since_epoch().count() *
            kNsPerDay -
        1 ==
    kMaxUnixNs);

// Days that ended in a positive leap second (23:59:60 UTC), from IERS
// Bulletin C (the list in IERS "Leap_Second.dat"): 27 since UTC began
// stepping in 1972, none after 2016-12-31 at the time of writing; a new one
// announced in a later Bulletin C is added here. Encoded as YYYYMMDD.
constexpr std::array<int, 27> kLeapSecondDays = {
    19720630, 19721231, 19731231, 19741231, 19751231, 19761231, 19771231, 19781231, 19791231,
    19810630, 19820630, 19830630, 19850630, 19871231, 19891231, 19901231, 19920630, 19930630,
    19940630, 19951231, 19970630, 19981231, 20051231, 20081231, 20120630, 20150630, 20161231};

void SetWhy(std::string* why, std::string text) {
  if (why) *why = std::move(text);
}

// Parses exactly `n` digits at text[pos..]; advances pos.
std::optional<int> Digits(std::string_view text, size_t& pos, size_t n) {
  if (pos + n > text.size()) return std::nullopt;
  int v = 0;
  for (size_t i = 0; i < n; ++i) {
    const char c = text[pos + i];
    if (!std::isdigit(static_cast<unsigned char>(c))) return std::nullopt;
    v = v * 10 + (c - '0');
  }
  pos += n;
  return v;
}

// Optional ".fff..." fraction → nanoseconds (digits beyond 9 are truncated).
std::optional<TimeNs> Fraction(std::string_view text, size_t& pos) {
  if (pos >= text.size() || text[pos] != '.') return TimeNs{0};
  ++pos;
  TimeNs ns = 0;
  int digits = 0;
  const size_t start = pos;
  while (pos < text.size() && std::isdigit(static_cast<unsigned char>(text[pos]))) {
    if (digits < 9) {
      ns = ns * 10 + (text[pos] - '0');
      ++digits;
    }
    ++pos;
  }
  if (pos == start) return std::nullopt;
  for (; digits < 9; ++digits) ns *= 10;
  return ns;
}

struct TimeOfDayFields {
  int h = 0, m = 0, s = 0;
  TimeNs frac = 0;
  TimeNs ns() const { return ((h * 60 + m) * 60 + s) * kNsPerSecond + frac; }
};

std::optional<TimeOfDayFields> TimeOfDay(std::string_view text, size_t& pos, bool colons,
                                         std::string* why) {
  const auto h = Digits(text, pos, 2);
  if (!h) return std::nullopt;
  if (colons && (pos >= text.size() || text[pos++] != ':')) return std::nullopt;
  const auto m = Digits(text, pos, 2);
  if (!m) return std::nullopt;
  if (colons && (pos >= text.size() || text[pos++] != ':')) return std::nullopt;
  const auto s = Digits(text, pos, 2);
  if (!s) return std::nullopt;
  if (*h > 23 || *m > 59 || *s > 60) {
    SetWhy(why, fmt::format("{:02d}:{:02d}:{:02d} is not a time of day", *h, *m, *s));
    return std::nullopt;
  }
  // A leap second is always the 61st second of 23:59.
  if (*s == 60 && (*h != 23 || *m != 59)) {
    SetWhy(why, fmt::format("{:02d}:{:02d}:60 is not a time of day (a leap second is 23:59:60)", *h,
                            *m));
    return std::nullopt;
  }
  const auto frac = Fraction(text, pos);
  if (!frac) return std::nullopt;
  return TimeOfDayFields{*h, *m, *s, *frac};
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  if (s.size() >= 2 && s.front() == '"' && s.back() == '"') s = s.substr(1, s.size() - 2);
  return s;
}

}  // namespace

bool HasLeapSecond(int year, int month, int day) {
  const int key = year * 10000 + month * 100 + day;
  return std::binary_search(kLeapSecondDays.begin(), kLeapSecondDays.end(), key);
}

TimeNs FromSecondsOrThrow(double s, std::string_view what) {
  if (const auto t = FromSecondsChecked(s)) return *t;
  throw InputError(fmt::format("{}: {} s is not a finite number of seconds within ±{:g} s", what, s,
                               kMaxAbsSeconds));
}

std::optional<ParsedTime> ParseUtc(std::string_view raw, std::string* why) {
  const std::string_view text = Trim(raw);
  size_t pos = 0;
  // Full date: YYYY-MM-DD[T ]HH:MM:SS[.f][Z]
  if (text.size() >= 19 && text[4] == '-' && text[7] == '-') {
    const auto y = Digits(text, pos, 4);
    ++pos;
    const auto mo = Digits(text, pos, 2);
    ++pos;
    const auto d = Digits(text, pos, 2);
    if (!y || !mo || !d || pos >= text.size() || (text[pos] != 'T' && text[pos] != ' '))
      return std::nullopt;
    ++pos;
    const auto tod = TimeOfDay(text, pos, true, why);
    if (!tod) return std::nullopt;
    if (pos < text.size() && text[pos] == 'Z') ++pos;
    if (pos != text.size()) return std::nullopt;
    using namespace std::chrono;
    const year_month_day ymd{year{*y}, month{static_cast<unsigned>(*mo)},
                             day{static_cast<unsigned>(*d)}};
    if (!ymd.ok()) {
      SetWhy(why, fmt::format("{:04d}-{:02d}-{:02d} is not a calendar date", *y, *mo, *d));
      return std::nullopt;
    }
    if (*y < kMinYear || *y > kMaxYear) {
      SetWhy(why,
             fmt::format("year {} is outside the supported range {}..{}", *y, kMinYear, kMaxYear));
      return std::nullopt;
    }
    if (tod->s == 60 && !HasLeapSecond(*y, *mo, *d)) {
      SetWhy(why, fmt::format("23:59:60 on {:04d}-{:02d}-{:02d}, a day without a leap second "
                              "(IERS Bulletin C)",
                              *y, *mo, *d));
      return std::nullopt;
    }
    const TimeNs days = sys_days{ymd}.time_since_epoch().count();
    return ParsedTime{days * kNsPerDay + tod->ns(), TimeBase::kUnixEpoch};
  }
  const bool colons = text.size() > 2 && text[2] == ':';
  const auto tod = TimeOfDay(text, pos, colons, why);
  if (!tod || pos != text.size()) return std::nullopt;
  if (tod->s == 60) {
    SetWhy(why,
           "23:59:60 without a date: a leap second cannot be checked on a bare time of day; "
           "give the full date");
    return std::nullopt;
  }
  return ParsedTime{tod->ns(), TimeBase::kTimeOfDay};
}

std::string FormatUtc(TimeNs t, TimeBase base) {
  // Floor division without overflow for every int64 (no negation of t).
  TimeNs day = t / kNsPerDay;
  TimeNs rem = t % kNsPerDay;
  if (rem < 0) {
    rem += kNsPerDay;
    --day;
  }
  const int h = static_cast<int>(rem / (3600 * kNsPerSecond));
  rem -= h * 3600 * kNsPerSecond;
  const int m = static_cast<int>(rem / (60 * kNsPerSecond));
  rem -= m * 60 * kNsPerSecond;
  const int s = static_cast<int>(rem / kNsPerSecond);
  const auto ns = rem - s * kNsPerSecond;
  if (base == TimeBase::kTimeOfDay) {
    // A time of day beyond 24 h (a track crossing midnight) keeps counting hours.
    return fmt::format("{:02d}:{:02d}:{:02d}.{:09d}", h + 24 * day, m, s, ns);
  }
  using namespace std::chrono;
  const year_month_day ymd{sys_days{days{day}}};
  return fmt::format("{:04d}-{:02d}-{:02d}T{:02d}:{:02d}:{:02d}.{:09d}Z", int(ymd.year()),
                     unsigned(ymd.month()), unsigned(ymd.day()), h, m, s, ns);
}

TimeNs NowUtc() {
  using namespace std::chrono;
  return duration_cast<nanoseconds>(system_clock::now().time_since_epoch()).count();
}

}  // namespace deptrack
