#pragma once
// Minimal CSV line handling for deptrack's own numeric formats (private).
// Hand-written on purpose: the formats are unquoted numeric rows, and what
// matters is a diagnostic per bad line naming the column, then going on;
// libraries such as fast-cpp-csv-parser stop the whole file at the first bad
// row and fix the column count at compile time.

#include <charconv>
#include <cmath>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"

namespace deptrack::io::csv {

inline std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r'))
    s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r'))
    s.remove_suffix(1);
  if (s.size() >= 2 && s.front() == '"' && s.back() == '"') s = s.substr(1, s.size() - 2);
  return s;
}

// Splits on ',' (or on runs of whitespace/tabs when the line has no comma, as
// MATLAB/LabVIEW exports sometimes are).
inline std::vector<std::string_view> Split(std::string_view line) {
  std::vector<std::string_view> out;
  if (line.find(',') != std::string_view::npos) {
    size_t start = 0;
    while (true) {
      const size_t comma = line.find(',', start);
      out.push_back(Trim(line.substr(start, comma - start)));
      if (comma == std::string_view::npos) break;
      start = comma + 1;
    }
    return out;
  }
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
    if (j > i) out.push_back(line.substr(i, j - i));
    i = j;
  }
  return out;
}

inline std::optional<double> ParseDouble(std::string_view s) {
  s = Trim(s);
  if (s.empty()) return std::nullopt;
  if (s.front() == '+') s.remove_prefix(1);
  double v = 0;
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || ptr != s.data() + s.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

inline bool IsBlankOrComment(std::string_view line) {
  const auto t = Trim(line);
  return t.empty() || t.front() == '#';
}

// Splits text into lines (without the newline; a trailing '\r' is kept and
// trimmed by the cell functions).
inline std::vector<std::string> SplitLines(std::string_view text) {
  std::vector<std::string> lines;
  size_t start = 0;
  while (start < text.size()) {
    const size_t nl = text.find('\n', start);
    const size_t end = nl == std::string_view::npos ? text.size() : nl;
    lines.emplace_back(text.substr(start, end - start));
    if (nl == std::string_view::npos) break;
    start = nl + 1;
  }
  return lines;
}

// Reads a whole text file as lines, without a UTF-8 byte-order mark; throws
// InputError when it cannot be read, is not a regular file or is larger than
// files::kMaxTableBytes.
inline std::vector<std::string> ReadLines(const std::string& path,
                                          std::string_view what = "CSV file") {
  return SplitLines(files::ReadTextFile(path, what, files::kMaxTableBytes));
}

// Column index by header name; -1 when absent.
inline int Column(const std::vector<std::string_view>& header, std::string_view name) {
  for (size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return static_cast<int>(i);
  return -1;
}

}  // namespace deptrack::io::csv
