#include "deptrack/video/stamps.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "io/csv.hpp"

namespace deptrack::video {

std::string StampsPathFor(const std::string& video_path) { return video_path + ".stamps.csv"; }

io::ReadResult<std::vector<FrameStamp>> ReadFrameStamps(const std::string& path,
                                                        TimeBase* base_out) {
  namespace csv = io::csv;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw InputError(fmt::format(
        "{}: timestamp sidecar not found (a video needs <video>.stamps.csv with a 'frame,utc' "
        "row per frame giving each frame's UTC stamp)",
        path));
  }
  const auto lines = csv::ReadLines(path);
  io::ReadResult<std::vector<FrameStamp>> result;
  size_t first = 0;
  while (first < lines.size() && csv::IsBlankOrComment(lines[first])) ++first;
  if (first == lines.size()) throw InputError(path + ": empty file (no header, no rows)");
  const auto header = csv::Split(lines[first]);
  const int c_frame = csv::Column(header, "frame"), c_utc = csv::Column(header, "utc");
  if (c_frame < 0 || c_utc < 0) {
    throw InputError(fmt::format("{}:{}: header lacks the column '{}' (need frame,utc)", path,
                                 first + 1, c_frame < 0 ? "frame" : "utc"));
  }
  const int c_vis = csv::Column(header, "visible"), c_u = csv::Column(header, "u_true_px"),
            c_v = csv::Column(header, "v_true_px"), c_area = csv::Column(header, "area_true_px");
  const bool has_truth = c_vis >= 0 && c_u >= 0 && c_v >= 0 && c_area >= 0;
  if (!has_truth && (c_vis >= 0 || c_u >= 0 || c_v >= 0 || c_area >= 0)) {
    throw InputError(fmt::format(
        "{}:{}: truth columns must come together: visible,u_true_px,v_true_px,area_true_px", path,
        first + 1));
  }
  const int c_whole = has_truth ? csv::Column(header, "whole_in_view") : -1;
  int needed = std::max(c_frame, c_utc);
  if (has_truth) needed = std::max({needed, c_vis, c_u, c_v, c_area, c_whole});
  std::optional<TimeBase> base;
  int last_line = 0;
  for (size_t i = first + 1; i < lines.size(); ++i) {
    if (csv::IsBlankOrComment(lines[i])) continue;
    const int line_no = static_cast<int>(i + 1);
    const auto cells = csv::Split(lines[i]);
    auto reject = [&](std::string msg) {
      result.rejected.push_back({path, line_no, std::move(msg)});
    };
    if (static_cast<int>(cells.size()) <= needed) {
      reject(fmt::format("{} columns, header has {}", cells.size(), header.size()));
      continue;
    }
    const auto f = csv::ParseDouble(cells[c_frame]);
    if (!f || *f != std::floor(*f) || *f < 0 || *f > 9e15) {
      reject(fmt::format("frame '{}' is not a non-negative integer", cells[c_frame]));
      continue;
    }
    const auto t = ParseUtc(cells[c_utc]);
    if (!t) {
      reject(fmt::format("utc '{}' is not an ISO 8601 UTC stamp or HH:MM:SS[.s]", cells[c_utc]));
      continue;
    }
    if (!base) base = t->base;
    if (*base != t->base) {
      reject("mixes a bare time of day with full dates; use one kind per file");
      continue;
    }
    FrameStamp s;
    s.frame = static_cast<std::int64_t>(*f);
    s.utc = t->t;
    if (has_truth) {
      StampTruth truth;
      const auto vis = cells[c_vis];
      if (vis != "0" && vis != "1") {
        reject(fmt::format("visible '{}' is not 0 or 1", vis));
        continue;
      }
      if (vis == "1") {
        const auto u = csv::ParseDouble(cells[c_u]), v = csv::ParseDouble(cells[c_v]),
                   area = csv::ParseDouble(cells[c_area]);
        if (!u || !v || !area || *area < 0) {
          reject("a visible frame needs finite u_true_px, v_true_px and area_true_px >= 0");
          continue;
        }
        truth = {true, *u, *v, *area, true};
        if (c_whole >= 0) {
          const auto whole = cells[c_whole];
          if (whole != "0" && whole != "1") {
            reject(fmt::format("whole_in_view '{}' is not 0 or 1", whole));
            continue;
          }
          truth.whole = whole == "1";
        }
      }
      s.truth = truth;
    }
    // Out-of-order rows cannot be skipped like a bad row: the frame ↔ stamp
    // mapping itself would be wrong, so the sidecar is refused.
    if (!result.value.empty()) {
      const auto& prev = result.value.back();
      if (s.frame <= prev.frame) {
        throw InputError(fmt::format("{}:{}: frame {} does not increase (line {} has frame {})",
                                     path, line_no, s.frame, last_line, prev.frame));
      }
      if (s.utc <= prev.utc) {
        throw InputError(fmt::format(
            "{}:{}: stamp {} is not after the previous frame's {} (line {}); stamps must be "
            "strictly increasing",
            path, line_no, FormatUtc(s.utc, *base), FormatUtc(prev.utc, *base), last_line));
      }
    }
    result.value.push_back(s);
    last_line = line_no;
  }
  if (base_out) *base_out = base.value_or(TimeBase::kUnixEpoch);
  return result;
}

void WriteFrameStamps(const std::string& path, const std::vector<FrameStamp>& stamps,
                      TimeBase base) {
  std::ofstream out(path);
  if (!out) throw InputError(path + ": cannot open for writing");
  bool truth = false;
  for (const auto& s : stamps) truth = truth || s.truth.has_value();
  out << (truth ? "frame,utc,visible,u_true_px,v_true_px,area_true_px,whole_in_view\n"
                : "frame,utc\n");
  for (const auto& s : stamps) {
    out << s.frame << ',' << FormatUtc(s.utc, base);
    if (truth) {
      if (s.truth && s.truth->visible)
        out << fmt::format(",1,{:.4f},{:.4f},{:.2f},{}", s.truth->u_px, s.truth->v_px,
                           s.truth->area_px, s.truth->whole ? 1 : 0);
      else
        out << ",0,,,,";
    }
    out << '\n';
  }
  if (!out) throw InputError(path + ": write failed");
}

}  // namespace deptrack::video
