#pragma once
// Accuracy of a 3-D track against a truth track: errors along-track,
// cross-track and in height (runway frame), horizontal and vertical SD and
// RMS overall and per range bin (the form of the dissertation's Table 3),
// and how well the track's own σ describes its errors. Pure functions.

#include <Eigen/Core>
#include <limits>
#include <string>
#include <vector>

#include "deptrack/core/time.hpp"
#include "deptrack/geo/geodesy.hpp"
#include "deptrack/io/tracks.hpp"

namespace deptrack::analysis {

// One estimated position as read back from a points CSV.
struct TrackPoint {
  TimeNs t = 0;
  Eigen::Vector3d p_enu_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d sigma_enu_m = Eigen::Vector3d::Constant(-1);  // -1 = not given
  std::string status;                                           // "ok", "monocular", ...
};

struct PointTrack {
  TimeBase base = TimeBase::kUnixEpoch;
  std::vector<TrackPoint> points;
  int rows = 0;            // all rows read, including those without a 3-D point
  int monocular_rows = 0;  // fused states one camera only supported ("..._mono")
};

// Reads the CSV written by `deptrack triangulate` or the filtered/smoothed
// tracks of `deptrack replay` (columns found by header name: utc, e_m, n_m,
// u_m, sigma_e_m, sigma_n_m, sigma_u_m, status). Rows whose status is not
// ok, filtered or smoothed (or, with include_monocular, filtered_mono or
// smoothed_mono), or without a 3-D point, are counted but not returned.
// Cells are checked: utc in core/time's range, e_m, n_m, u_m finite within
// ±io::kMaxAbsEnuM, sigmas (all three, or all three empty) in [0, kMaxAbsEnuM];
// a bad cell rejects its line naming the column.
io::ReadResult<PointTrack> ReadPointsCsv(const std::string& path, bool include_monocular = false);
// The same from text (UTF-8 byte-order mark skipped); `source_name` names
// the input in messages.
io::ReadResult<PointTrack> ParsePointsCsv(const std::string& text, const std::string& source_name,
                                          bool include_monocular = false);

struct ErrorStats {
  int n = 0;
  double mean = 0, sd = 0, rms = 0, max_abs = 0;
};

struct BinStats {
  double range_min_m = 0, range_max_m = 0;  // horizontal range from the ENU origin
  ErrorStats along, cross, height, horizontal, vertical;
};

struct Evaluation {
  int n_points = 0;                 // 3-D points with truth at their stamp
  int n_without_truth = 0;          // points outside the truth track
  int n_beyond_range = 0;           // points farther than max_range_m (not evaluated)
  ErrorStats along, cross, height;  // runway frame, metres
  ErrorStats horizontal;            // |(dE, dN)|, metres
  ErrorStats vertical;              // dU, metres
  std::vector<BinStats> bins;
  // Fraction of points whose error is inside 3σ on every axis (where σ given).
  double within_3sigma = -1;
  // The same per ENU axis (E, N, U; -1 when no σ given). On a runway near
  // north-south, E is about cross-track, N along-track, U height.
  Eigen::Vector3d within_3sigma_enu = Eigen::Vector3d::Constant(-1);
  double first_range_m = 0, last_range_m = 0;
};

// `range_edges_m` are the bin edges of horizontal range from the origin;
// points whose true position is farther than max_range_m are left out.
Evaluation Evaluate(const PointTrack& track, const io::TruthTrack& truth,
                    const geo::LocalFrame& frame, const geo::RunwayFrame& runway,
                    const std::vector<double>& range_edges_m = {0, 1000, 2000, 3000, 5000, 8000,
                                                                20000},
                    double max_range_m = std::numeric_limits<double>::infinity());

// A plain-text report with a Markdown table per range bin.
std::string FormatEvaluation(const Evaluation& e);

}  // namespace deptrack::analysis
