#pragma once
// Reading what a departure analysis needs and writing what it gives:
//
// Inputs
// - the fused-track CSV (smoothed.csv of a departure folder or a replay),
//   columns found by name; the position covariance's off-diagonal terms
//   (cov_en_m2, cov_eu_m2, cov_nu_m2) and the velocity σ (sigma_ve_mps,
//   sigma_vn_mps, sigma_vu_mps) when present (older files: zero and, for
//   velocity, derived from the position σ over the state spacing);
// - a GPS truth track (io::TruthTrack), turned into states with zero σ and
//   velocities by central differences, to analyse the truth the same way;
// - the analysis options, `[analysis]` of a TOML file (README).
//
// Outputs of one departure (`deptrack analyze`), all written atomically:
//   analysis.json  format "deptrack-analysis/1": id, criteria, options,
//                  runway {name, der, elevation_m, elevation_offset_m},
//                  track {first_utc, last_utc, states, starts_after_der,
//                  max_height_ft, max_track_distance_nm}, aircraft {size_m,
//                  type} when known, figures [{key, label, unit, value,
//                  sigma, limit, margin, margin_sigma, verdict, note,
//                  at_along_m, at_height_m, at_utc}] (null for NaN), failed
//                  [keys], undecided [keys], verdict ("fail" if any figure
//                  failed, else "undecided" if any is, else "pass")
//   profile.csv    the runway-frame profile with σ (ProfileCsv)
//   adsb.csv       the track in ADS-B analysis libraries' column names
//   track.geojson  the track, the runway and the obstacles (RFC 7946)
//   track.kml      the track for Google Earth (altitudes MSL)

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "deptrack/analysis/departure.hpp"
#include "deptrack/io/tracks.hpp"

namespace deptrack::analysis {

struct FusedTrack {
  TimeBase base = TimeBase::kUnixEpoch;
  std::vector<TrackState> states;
  int rows = 0, monocular_rows = 0;
  double size_m = 0;  // the last size_m column given, 0 when none
};
io::ReadResult<FusedTrack> ReadFusedTrack(const std::string& path, bool include_monocular);
io::ReadResult<FusedTrack> ParseFusedTrack(const std::string& text, const std::string& source_name,
                                           bool include_monocular);

// The truth samples as states in `frame`: zero covariance, velocity by
// central differences (one-sided at the ends). Throws InputError with fewer
// than two samples.
std::vector<TrackState> TruthStates(const io::TruthTrack& truth, const geo::LocalFrame& frame);

// `[analysis]` of a TOML file: criteria ("terps" | "pans-ops"),
// segments_nm ([[from, to], ...]), decision_sigma, turn_heading_change_deg,
// include_monocular. Unknown keys and bad values throw ConfigError naming
// the file, line and key.
AnalysisOptions LoadAnalysisOptions(const std::string& path);
AnalysisOptions AnalysisOptionsFromToml(const std::string& text, const std::string& source_name);

// Context of a departure for the outputs.
struct DepartureInfo {
  std::string id;           // departure folder name, or what the user gave
  std::string runway_name;  // site's [runway] name
  std::string site_name;
  std::string aircraft;  // identification or type when known, else ""
  double size_m = 0;     // measured size, 0 when unknown
};

nlohmann::ordered_json AnalysisJson(const DepartureAnalysis& a, const RunwayGeometry& g,
                                    const DepartureInfo& info);
std::string ProfileCsv(const Profile& p, const RunwayGeometry& g);
std::string AdsbCsv(const Profile& p, const RunwayGeometry& g, const std::string& id);
std::string GeoJson(const Profile& p, const RunwayGeometry& g, const DepartureInfo& info);
std::string Kml(const Profile& p, const RunwayGeometry& g, const DepartureInfo& info);

// One departure folder analysed (`deptrack analyze DIR`): its smoothed.csv
// (filtered.csv when there is no smoothed track), departure.json for the
// id, time and size, and the site it was recorded at: `site` when given,
// else the folder's own site.toml (recorded since format 1 of the
// archive). `truth` (optional) is analysed the same way, over the time
// span of the track.
struct FolderAnalysis {
  DepartureAnalysis analysis;
  RunwayGeometry geometry;
  DepartureInfo info;
  nlohmann::ordered_json json;  // AnalysisJson, plus "truth" (its figures) when given
  std::optional<DepartureAnalysis> truth;
  std::vector<std::string> warnings;  // rejected lines of the inputs, named
};
// Throws InputError (naming the file) when the folder cannot be analysed.
FolderAnalysis AnalyzeDepartureFolder(const std::string& folder, const AnalysisOptions& options,
                                      const site::Site* site = nullptr,
                                      const io::TruthTrack* truth = nullptr);
// Writes analysis.json, profile.csv, adsb.csv, track.geojson, track.kml
// (and truth_profile.csv with a truth) into out_dir (created).
void WriteAnalysisOutputs(const FolderAnalysis& a, const std::string& out_dir);

}  // namespace deptrack::analysis
