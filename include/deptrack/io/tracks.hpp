#pragma once
// In-memory forms of the tabular inputs and outputs: per-camera 2-D tracks
// and GPS truth tracks, and their CSV readers/writers. Formats documented in
// README.md ("File formats").

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "deptrack/core/error.hpp"
#include "deptrack/core/time.hpp"
#include "deptrack/geo/geodesy.hpp"

namespace deptrack::io {

enum class DetectionState { kDetected, kCoasting, kNone };

// Axis-aligned bounding box of a blob, pixels (x, y of the top-left pixel);
// width 0 = not known.
struct PixelBox {
  int x = 0, y = 0, width = 0, height = 0;
  bool empty() const { return width <= 0 || height <= 0; }
  // Whether a point (pixel centres at whole coordinates) lies inside.
  bool Contains(const Eigen::Vector2d& p) const {
    return p.x() >= x && p.x() < x + width && p.y() >= y && p.y() < y + height;
  }
};

// One camera's measurement at one instant.
struct Observation2d {
  TimeNs t = 0;              // UTC stamp of the measurement
  std::int64_t frame = -1;   // frame index, -1 when unknown
  Eigen::Vector2d px{0, 0};  // centroid, pixels
  double area_px = 0.0;      // blob area, pixels
  PixelBox bbox;             // blob bounding box (empty when not known)
  DetectionState state = DetectionState::kDetected;
  double sigma_px = 0.0;  // measured one-sigma centroid noise, pixels, 0 = unknown
  // The camera's hypothesis (track) this belongs to: a camera's tracker may
  // follow several objects at once (track::MultiTracker); -1 = not known.
  int track = -1;
  // 1: the stereo fusion took it as the departing aircraft's; 0: it did
  // not (another hypothesis was selected); -1: not known.
  int fused = -1;
  // Steady-clock time its frame arrived (live latency), 0 = not known. Not
  // written to any file.
  std::int64_t frame_mono_ns = 0;
};

struct Track2d {
  std::string camera;  // camera name
  TimeBase base = TimeBase::kUnixEpoch;
  std::vector<Observation2d> obs;  // sorted by t
};

// One GPS truth sample, already converted to geodetic WGS-84.
struct TruthSample {
  TimeNs t = 0;
  geo::Lla lla;
};

struct TruthTrack {
  TimeBase base = TimeBase::kUnixEpoch;
  std::vector<TruthSample> samples;  // sorted by t
};

// Plausible ranges of the numbers in the CSVs. A cell that is not a finite
// number or lies outside its range rejects the line (a Diagnostic naming the
// file, line and column); the rest of the file is still used. Text entry
// points (Parse*) skip a UTF-8 byte-order mark at the start.
//   pixels: |u|, |v|, |bbox_x|, |bbox_y| <= kMaxAbsPixel; bbox_w, bbox_h in
//           [0, kMaxAbsPixel]; areas in [0, kMaxAreaPx] (a 1e5 x 1e5 image)
//   frame:  integer in [0, kMaxFrameIndex] (-1 or empty = not known)
//   LLA:    latitude in [-90, 90], longitude in [-180, 180] degrees; the
//           ellipsoidal height, after unit and datum conversion, in
//           [kMinHeightM, kMaxHeightM]
//   ECEF:   |p| in [kMinEcefRadiusM, kMaxEcefRadiusM], then the LLA checks
//   ENU:    |E|, |N|, |U| and sigmas within kMaxAbsEnuM (sigmas >= 0)
//   geoid separation (a parameter, not a cell): |N| <= kMaxAbsGeoidSeparationM
inline constexpr double kMaxAbsPixel = 1e5;
inline constexpr double kMaxAreaPx = 1e10;
inline constexpr double kMaxFrameIndex = 9e15;
inline constexpr double kMinHeightM = -1000.0;
inline constexpr double kMaxHeightM = 100'000.0;
inline constexpr double kMinEcefRadiusM = 6.0e6;
inline constexpr double kMaxEcefRadiusM = 7.0e6;
inline constexpr double kMaxAbsGeoidSeparationM = 200.0;  // the real geoid: -107..+86 m
inline constexpr double kMaxAbsEnuM = 1e6;

template <typename T>
struct ReadResult {
  T value;
  std::vector<Diagnostic> rejected;   // bad lines, each named; the rest is in value
  std::vector<std::string> warnings;  // what the reader changed, e.g. spread stamps
};

// deptrack's own 2-D track CSV: header
// "utc,frame,u_px,v_px,area_px[,bbox_x,bbox_y,bbox_w,bbox_h][,state]".
// Other columns are ignored; rows with state "none" are kept as kNone.
// The path version reads the file (size limit, directory/device refused) and
// calls the text version; `source_name` names the input in every message.
ReadResult<Track2d> ReadTrack2dCsv(const std::string& path, const std::string& camera);
ReadResult<Track2d> ParseTrack2dCsv(const std::string& text, const std::string& source_name,
                                    const std::string& camera);
void WriteTrack2dCsv(const std::string& path, const Track2d& track);

// The dissertation's Appendix C layout: one row per instant holding both
// cameras. Column order is configurable; the default is the brief's
// "remote x, y, area, master x, y, area, UTC". (320, 240, 0) is "no
// detection" and becomes kNone. Returns one Track2d per camera.
// Repeated stamps: with row_rate > 0 they are spread (SpreadRepeatedStamps in
// io/dissertation_csv.hpp); without, they are reported and the first row of a
// stamp is kept. The same rows with GPS truth added: ReadCombinedCsv there.
struct DissertationLayout {
  int remote_x = 0, remote_y = 1, remote_area = 2;
  int master_x = 3, master_y = 4, master_area = 5;
  int utc = 6;
  bool has_header = false;  // autodetected when the first row is not numeric
  double row_rate = 0.0;    // rows per second under one repeated stamp; 0 = do not spread
};
struct DissertationTracks {
  Track2d master;
  Track2d remote;
};
ReadResult<DissertationTracks> ReadDissertationCsv(const std::string& path,
                                                   const DissertationLayout& layout = {});
ReadResult<DissertationTracks> ParseDissertationCsv(const std::string& text,
                                                    const std::string& source_name,
                                                    const DissertationLayout& layout = {});

// GPS truth CSV: header names say the unit and datum, e.g.
//   utc,lat_deg,lon_deg,h_ellipsoid_m        (or h_ellipsoid_ft)
//   utc,lat_deg,lon_deg,h_msl_ft             (needs geoid_separation_m)
//   utc,x_ecef_m,y_ecef_m,z_ecef_m
ReadResult<TruthTrack> ReadTruthCsv(const std::string& path,
                                    std::optional<double> geoid_separation_m);
ReadResult<TruthTrack> ParseTruthCsv(const std::string& text, const std::string& source_name,
                                     std::optional<double> geoid_separation_m);
void WriteTruthCsv(const std::string& path, const TruthTrack& truth);

// Truth position (ENU, metres) at time t by linear interpolation in ECEF
// between the bracketing samples; nullopt outside the track or across a gap
// longer than max_gap.
std::optional<Eigen::Vector3d> InterpolateTruthEnu(const TruthTrack& truth,
                                                   const geo::LocalFrame& frame, TimeNs t,
                                                   TimeNs max_gap = 2 * kNsPerSecond);

}  // namespace deptrack::io
