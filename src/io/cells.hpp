#pragma once
// Range-checked CSV cells for the readers (private). A cell that is not a
// finite number, or lies outside the quantity's documented range, becomes a
// message naming the column by number and header name; the reader turns it
// into a Diagnostic for the line.

#include <fmt/format.h>

#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "deptrack/core/files.hpp"
#include "deptrack/core/time.hpp"
#include "io/csv.hpp"

namespace deptrack::io::cells {

// Lines of a text, without a leading UTF-8 byte-order mark (so the header's
// first column is still recognised).
inline std::vector<std::string> TextLines(std::string_view text) {
  return csv::SplitLines(files::StripBom(text));
}

// "column 3 (u_px)": 1-based, as a spreadsheet counts.
inline std::string ColumnName(int col, std::string_view name) {
  return fmt::format("column {} ({})", col + 1, name);
}

// cells[col] as a finite number in [lo, hi]; nullopt with *error set when
// it is not.
inline std::optional<double> Number(const std::vector<std::string_view>& cells, int col,
                                    std::string_view name, double lo, double hi,
                                    std::string_view unit, std::string* error) {
  const std::string_view cell = cells[static_cast<size_t>(col)];
  const auto v = csv::ParseDouble(cell);
  if (!v) {
    *error = fmt::format("{}: '{}' is not a finite number", ColumnName(col, name), cell);
    return std::nullopt;
  }
  if (*v < lo || *v > hi) {
    // fmt rather than operator+ on strings: GCC 12 at -O3 warns falsely
    // (-Wrestrict) on `" " + std::string(...)`.
    const std::string u = unit.empty() ? std::string() : fmt::format(" {}", unit);
    *error = fmt::format("{}: {}{} is outside the plausible range [{:g}, {:g}]{}",
                         ColumnName(col, name), cell, u, lo, hi, u);
    return std::nullopt;
  }
  return v;
}

// cells[col] as an integer in [lo, hi] (written as an integer or an
// integral decimal such as "12.0").
inline std::optional<std::int64_t> Integer(const std::vector<std::string_view>& cells, int col,
                                           std::string_view name, double lo, double hi,
                                           std::string* error) {
  const std::string_view cell = cells[static_cast<size_t>(col)];
  const auto v = csv::ParseDouble(cell);
  if (!v || *v != std::floor(*v)) {
    *error = fmt::format("{}: '{}' is not an integer", ColumnName(col, name), cell);
    return std::nullopt;
  }
  if (*v < lo || *v > hi) {
    *error = fmt::format("{}: {} is outside the plausible range [{:g}, {:g}]",
                         ColumnName(col, name), cell, lo, hi);
    return std::nullopt;
  }
  return static_cast<std::int64_t>(*v);
}

// cells[col] as a UTC stamp (core/time's ParseUtc); nullopt with *error set,
// saying why, when it is not one. A time cell that a spreadsheet rewrote as a
// fraction of a day (0.4786...) parses as a number in [0, 1): the message
// says which time it would have been.
inline std::optional<ParsedTime> Time(const std::vector<std::string_view>& cells, int col,
                                      std::string_view name, std::string* error) {
  const std::string_view cell = cells[static_cast<size_t>(col)];
  std::string why;
  if (auto t = ParseUtc(cell, &why)) return t;
  const auto v = csv::ParseDouble(cell);
  if (v && *v >= 0.0 && *v < 1.0) {
    const TimeNs t = FromSeconds(*v * 86400.0);
    *error = fmt::format(
        "{}: time cell '{}' looks like a spreadsheet day fraction (≈{}); re-export the column as "
        "text HH:MM:SS.sss",
        ColumnName(col, name), cell, FormatUtc(t, TimeBase::kTimeOfDay).substr(0, 12));
  } else if (!why.empty()) {
    *error = fmt::format("{}: time cell '{}': {}", ColumnName(col, name), cell, why);
  } else {
    *error =
        fmt::format("{}: time cell '{}' is not HH:MM:SS[.s], HHMMSS[.s] or an ISO 8601 UTC stamp",
                    ColumnName(col, name), cell);
  }
  return std::nullopt;
}

// Every row of a file must have the time base of its first row (a bare time
// of day, or full dates).
struct TimeBaseGuard {
  std::optional<TimeBase> base;
  // Returns an error message when `b` differs from the first row's base.
  std::optional<std::string> Check(TimeBase b) {
    if (!base) base = b;
    if (*base != b)
      return std::string("mixes a bare time of day with full dates; use one kind per file");
    return std::nullopt;
  }
};

}  // namespace deptrack::io::cells
