#include "deptrack/video/stamps.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "io/cells.hpp"
#include "io/csv.hpp"

namespace deptrack::video {

std::string StampsPathFor(const std::string& video_path) { return video_path + ".stamps.csv"; }

io::ReadResult<std::vector<FrameStamp>> ReadFrameStamps(const std::string& path,
                                                        TimeBase* base_out) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    throw InputError(fmt::format(
        "{}: timestamp sidecar not found (a video needs <video>.stamps.csv with a 'frame,utc' "
        "row per frame giving each frame's UTC stamp)",
        path));
  }
  return ParseFrameStamps(files::ReadTextFile(path, "timestamp sidecar", files::kMaxTableBytes),
                          path, base_out);
}

io::ReadResult<std::vector<FrameStamp>> ParseFrameStamps(const std::string& text,
                                                         const std::string& path,
                                                         TimeBase* base_out) {
  namespace csv = io::csv;
  namespace cells = io::cells;
  const auto lines = cells::TextLines(text);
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
  cells::TimeBaseGuard guard;
  int last_line = 0;
  for (size_t i = first + 1; i < lines.size(); ++i) {
    if (csv::IsBlankOrComment(lines[i])) continue;
    const int line_no = static_cast<int>(i + 1);
    const auto row = csv::Split(lines[i]);
    auto reject = [&](std::string msg) {
      result.rejected.push_back({path, line_no, std::move(msg)});
    };
    if (static_cast<int>(row.size()) <= needed) {
      reject(fmt::format("{} columns, header has {}", row.size(), header.size()));
      continue;
    }
    std::string error;
    const auto f = cells::Integer(row, c_frame, "frame", 0, io::kMaxFrameIndex, &error);
    if (!f) {
      reject(error);
      continue;
    }
    const auto t = cells::Time(row, c_utc, "utc", &error);
    if (!t) {
      reject(error);
      continue;
    }
    if (auto err = guard.Check(t->base)) {
      reject(*err);
      continue;
    }
    FrameStamp s;
    s.frame = *f;
    s.utc = t->t;
    if (has_truth) {
      StampTruth truth;
      const auto vis = row[c_vis];
      if (vis != "0" && vis != "1") {
        reject(fmt::format("{}: '{}' is not 0 or 1", cells::ColumnName(c_vis, "visible"), vis));
        continue;
      }
      if (vis == "1") {
        const auto u =
            cells::Number(row, c_u, "u_true_px", -io::kMaxAbsPixel, io::kMaxAbsPixel, "px", &error);
        const auto v = u ? cells::Number(row, c_v, "v_true_px", -io::kMaxAbsPixel, io::kMaxAbsPixel,
                                         "px", &error)
                         : std::nullopt;
        const auto area =
            v ? cells::Number(row, c_area, "area_true_px", 0.0, io::kMaxAreaPx, "px", &error)
              : std::nullopt;
        if (!area) {
          reject("a visible frame needs u_true_px, v_true_px and area_true_px: " + error);
          continue;
        }
        truth = {true, *u, *v, *area, true};
        if (c_whole >= 0) {
          const auto whole = row[c_whole];
          if (whole != "0" && whole != "1") {
            reject(fmt::format("{}: '{}' is not 0 or 1",
                               cells::ColumnName(c_whole, "whole_in_view"), whole));
            continue;
          }
          truth.whole = whole == "1";
        }
      }
      s.truth = truth;
    }
    // Out-of-order rows and implausible gaps cannot be skipped like a bad
    // row: the frame <-> stamp mapping itself would be wrong, so the sidecar
    // is refused.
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
            path, line_no, FormatUtc(s.utc, *guard.base), FormatUtc(prev.utc, *guard.base),
            last_line));
      }
      if (s.utc - prev.utc > kMaxStampGap) {
        throw InputError(fmt::format(
            "{}:{}: stamp {} is {:.3f} s after the previous frame's {} (line {}); more than "
            "{:g} s between consecutive frames is not a recording (a clock jump?)",
            path, line_no, FormatUtc(s.utc, *guard.base), ToSeconds(s.utc - prev.utc),
            FormatUtc(prev.utc, *guard.base), last_line, ToSeconds(kMaxStampGap)));
      }
    }
    result.value.push_back(s);
    last_line = line_no;
  }
  if (base_out) *base_out = guard.base.value_or(TimeBase::kUnixEpoch);
  return result;
}

void WriteFrameStamps(const std::string& path, const std::vector<FrameStamp>& stamps,
                      TimeBase base) {
  files::AtomicFile file(path);
  std::ostream& out = file.out();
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
  file.Commit();
}

}  // namespace deptrack::video
