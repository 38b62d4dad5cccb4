#pragma once
// Command-line validators shared by the subcommands (README "Valid
// ranges"): every number must be finite and inside its documented range,
// and the message names the option (CLI11 prefixes it), the value and, for
// comma-separated lists, the element. CLI11's own CLI::Range is not enough:
// NaN passes it (every comparison with NaN is false), and an unsigned
// option converts "-1" to 2^64 - 1 without a word.

#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <optional>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "deptrack/io/dissertation_csv.hpp"

namespace deptrack::app::checks {

// An interval of real numbers; closed at each end unless told otherwise.
struct Interval {
  double lo = 0;
  double hi = 0;
  bool open_low = false;
  bool open_high = false;

  bool Contains(double v) const {
    return std::isfinite(v) && (open_low ? v > lo : v >= lo) && (open_high ? v < hi : v <= hi);
  }
};

// "[0.1, 1000] Hz", "(0, 90) degrees".
inline std::string Describe(const Interval& r, const std::string& unit) {
  std::string s =
      fmt::format("{}{}, {}{}", r.open_low ? "(" : "[", r.lo, r.hi, r.open_high ? ")" : "]");
  return unit.empty() ? s : s + " " + unit;
}

// The whole text as a double (as strtod reads it: "nan" and "inf" parse, to
// be refused by the range), or nullopt.
inline std::optional<double> ParseReal(const std::string& text) {
  if (text.empty()) return std::nullopt;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (end != text.c_str() + text.size()) return std::nullopt;
  return v;  // overflow gives ±inf, refused by the range
}

// The message for one value, or "" when it is valid. `what` names the
// value ("value", "element 2 (height)").
inline std::string CheckReal(const std::string& text, const Interval& r, const std::string& unit,
                             const std::string& what) {
  const std::optional<double> v = ParseReal(text);
  if (!v) return what + " '" + text + "' is not a number";
  if (!std::isfinite(*v)) {
    return what + " '" + text + "' is not a finite number (valid: " + Describe(r, unit) + ")";
  }
  if (!r.Contains(*v)) return what + " " + text + " is outside " + Describe(r, unit);
  return "";
}

// A finite real number in `r`.
inline CLI::Validator Real(Interval r, const std::string& unit = "") {
  return CLI::Validator([r, unit](std::string& text) { return CheckReal(text, r, unit, "value"); },
                        Describe(r, unit));
}
inline CLI::Validator Real(double lo, double hi, const std::string& unit = "") {
  return Real(Interval{lo, hi}, unit);
}

// A decimal integer in [lo, hi]: "-1" for a seed, "1e3" and "4.5" are refused.
inline CLI::Validator Integer(long long lo, long long hi, const std::string& unit = "") {
  const std::string desc =
      "[" + std::to_string(lo) + ", " + std::to_string(hi) + "]" + (unit.empty() ? "" : " " + unit);
  return CLI::Validator(
      [lo, hi, desc](std::string& text) -> std::string {
        const char* first = text.c_str();
        const char* last = first + text.size();
        if (first != last && *first == '+') ++first;
        long long v = 0;
        const auto [ptr, ec] = std::from_chars(first, last, v);
        if (ec == std::errc::result_out_of_range) return "value " + text + " is outside " + desc;
        if (ec != std::errc() || ptr != last || first == last) {
          return "value '" + text + "' is not an integer (valid: " + desc + ")";
        }
        if (v < lo || v > hi) return "value " + text + " is outside " + desc;
        return "";
      },
      desc);
}

// One element of a comma-separated list option: its name for messages
// ("latitude"; empty for plain lists), range and unit.
struct Element {
  std::string name;
  Interval range;
  std::string unit;
};

// A list option of exactly `elements.size()` numbers (--lla LAT,LON,H):
// each element checked against its own range; the message names it.
inline CLI::Option* Elements(CLI::Option* opt, const std::vector<Element>& elements) {
  std::string desc;
  for (size_t i = 0; i < elements.size(); ++i) {
    const Element& e = elements[i];
    desc += (i ? ", " : "") + e.name + " " + Describe(e.range, e.unit);
    const std::string what = "element " + std::to_string(i + 1) + " (" + e.name + ")";
    opt->check(
        CLI::Validator(
            [e, what](std::string& text) { return CheckReal(text, e.range, e.unit, what); }, "")
            .application_index(static_cast<int>(i)));
  }
  opt->check(CLI::Validator([](std::string&) { return std::string(); }, desc));
  return opt;
}

// A list option of 1 to `max_count` numbers (--heights 0,50,100), each in
// `r`; the message names the element by position and value.
inline CLI::Option* EachReal(CLI::Option* opt, Interval r, const std::string& unit, int max_count) {
  for (int i = 0; i < max_count; ++i) {
    const std::string what = "element " + std::to_string(i + 1);
    opt->check(
        CLI::Validator(
            [r, unit, what](std::string& text) { return CheckReal(text, r, unit, what); }, "")
            .application_index(i));
  }
  // More elements than that: CLI11's "At Most N required but received M".
  opt->expected(1, max_count);
  const std::string desc = "each " + Describe(r, unit);
  opt->check(CLI::Validator([](std::string&) { return std::string(); }, desc));
  return opt;
}

// The column names of a combined (Appendix C1) file, comma-separated: the
// reader's own check, so a bad name is a usage error naming it.
inline CLI::Validator CombinedColumns() {
  return CLI::Validator(
      [](std::string& text) {
        std::string error;
        if (!io::CombinedLayoutFromNames(io::SplitColumnNames(text), false, &error)) return error;
        return std::string();
      },
      "NAMES");
}

}  // namespace deptrack::app::checks
