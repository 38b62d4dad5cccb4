#pragma once
// The dissertation's calibration-flight layout (its Appendix C1): one row per
// instant holding both cameras' pixels and the GPS position, and the handling
// of the whole-second stamps such spreadsheets carry (five rows per second
// under one stamp). Formats documented in README.md ("Combined calibration
// CSV").

#include <optional>
#include <string>
#include <vector>

#include "deptrack/core/error.hpp"
#include "deptrack/core/time.hpp"
#include "deptrack/io/tracks.hpp"

namespace deptrack::io {

// The largest --row-rate accepted, rows per second.
inline constexpr double kMaxRowRate = 1000.0;

// What SpreadRepeatedStamps did, for the warning.
struct StampSpread {
  double row_rate = 0.0;
  int rows_spread = 0;    // rows given a new stamp (row 0 of an end-aligned stamp included)
  int seconds = 0;        // stamps whose rows were spread or moved
  int end_aligned = 0;    // of those, short stamps that begin a run, aligned to the second's end
  int short_seconds = 0;  // of those, other stamps with fewer rows than the second holds
  int rows_dropped = 0;   // rows a stamp could not hold (rejected, each named)
  std::string Describe() const;  // "spread 140 repeated stamps at 5 rows/s over 28 seconds ..."
};

// Puts rows in time order (stable: file order within one stamp) and resolves
// repeated stamps. `t` holds each row's stamp, `lines` its line number.
// row_rate == 0: a repeated stamp is reported as a duplicate (the message
// suggests --row-rate) and the first row of the stamp is kept.
// row_rate > 0: the k rows of a repeated stamp s become s + j / row_rate,
// j = 0..k-1 (row j in file order). A whole-second stamp with fewer rows
// than the second holds that begins a run (the file's first stamp, or the
// first after a missing second) is aligned to the end of its second instead
// (j + slots - k), since logging most likely began part-way through it. A row
// whose spread stamp would reach s + 1 s or the next stamp in the file is
// rejected (named, with the count of rows the stamp holds); the rest are kept.
// Returns the indices of the kept rows in time order, with t updated.
std::vector<size_t> SpreadRepeatedStamps(std::vector<TimeNs>& t, const std::vector<int>& lines,
                                         double row_rate, const std::string& path,
                                         std::vector<Diagnostic>& rejected,
                                         StampSpread* spread = nullptr);

// SpreadRepeatedStamps over rows with a member `t`; adds the warning (when
// anything was spread) to `warnings`.
template <typename Row>
void SpreadRowStamps(std::vector<Row>& rows, std::vector<int>& lines, double row_rate,
                     const std::string& path, std::vector<Diagnostic>& rejected,
                     std::vector<std::string>* warnings) {
  std::vector<TimeNs> t(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) t[i] = rows[i].t;
  StampSpread spread;
  const auto keep = SpreadRepeatedStamps(t, lines, row_rate, path, rejected, &spread);
  std::vector<Row> out;
  std::vector<int> out_lines;
  out.reserve(keep.size());
  out_lines.reserve(keep.size());
  for (const size_t i : keep) {
    out.push_back(rows[i]);
    out.back().t = t[i];
    out_lines.push_back(lines[i]);
  }
  rows = std::move(out);
  lines = std::move(out_lines);
  if (warnings && row_rate > 0) warnings->push_back(path + ": " + spread.Describe());
}

// Columns of a combined file, 0-based; -1 = absent. Pixels and UTC as in the
// Appendix C layout; the truth either ECEF (x_ecef, y_ecef, z_ecef, metres)
// or geodetic (lat, lon degrees, height in height_unit above height_datum).
struct CombinedLayout {
  int remote_x = -1, remote_y = -1, remote_area = -1;
  int master_x = -1, master_y = -1, master_area = -1;
  int utc = -1;
  int x_ecef = -1, y_ecef = -1, z_ecef = -1;
  int lat = -1, lon = -1, height = -1;
  std::string height_name;  // h_ellipsoid_m, h_ellipsoid_ft, h_msl_m or h_msl_ft
  geo::LengthUnit height_unit = geo::LengthUnit::kMetre;
  geo::HeightDatum height_datum = geo::HeightDatum::kEllipsoid;
  bool ecef() const { return x_ecef >= 0; }
};

// The column order of a headerless combined file when none is given:
// Appendix C's seven columns, then ECEF.
inline constexpr const char* kDefaultCombinedColumns =
    "remote_x,remote_y,remote_area,master_x,master_y,master_area,utc,x_ecef_m,y_ecef_m,z_ecef_m";

// Column names (a header row or --columns) → layout. Names are compared
// ignoring case, surrounding blanks, and ' ' / '-' versus '_' (so "Remote X"
// is remote_x). Accepted: remote_x, remote_y, remote_area, master_x,
// master_y, master_area (each also with _px), utc (or time, utc_time),
// x_ecef_m, y_ecef_m, z_ecef_m (or ecef_x_m, ...), lat_deg, lon_deg and one
// of h_ellipsoid_m, h_ellipsoid_ft, h_msl_m, h_msl_ft; "-" or "skip" for a
// column to ignore. An unknown name is ignored when `allow_unknown` (a
// header) and an error otherwise (a typed --columns). Returns nullopt with
// *error set when a name repeats, is unknown, or a needed column is missing.
std::optional<CombinedLayout> CombinedLayoutFromNames(const std::vector<std::string>& names,
                                                      bool allow_unknown, std::string* error);

// Splits "a,b,c" into names (for --columns).
std::vector<std::string> SplitColumnNames(const std::string& list);

struct CombinedOptions {
  // Column order, for a headerless file or to override the header; empty =
  // the header's names, or kDefaultCombinedColumns without a header.
  std::vector<std::string> columns;
  double row_rate = 0.0;                     // see SpreadRepeatedStamps
  std::optional<double> geoid_separation_m;  // needed for MSL heights
};

struct CombinedFlight {
  DissertationTracks tracks;  // both cameras' pixels; (320, 240, 0) = kNone
  TruthTrack truth;           // the GPS position of every row, same stamps
  int data_rows = 0;          // data rows in the file (before rejections)
};

// Reads a combined file: a first line whose first cell is not a number is a
// header (its names select the columns unless options.columns is given).
// A row with a bad pixel, time or truth cell is rejected whole (file:line:
// reason). Stamps are shared by the pixels and the truth of a row.
// Throws InputError when the file cannot be used at all (no data rows, the
// columns do not name pixels, UTC and a truth position, MSL without a geoid
// separation, a row rate outside (0, kMaxRowRate]).
ReadResult<CombinedFlight> ReadCombinedCsv(const std::string& path, const CombinedOptions& options);
ReadResult<CombinedFlight> ParseCombinedCsv(const std::string& text, const std::string& source_name,
                                            const CombinedOptions& options);

}  // namespace deptrack::io
