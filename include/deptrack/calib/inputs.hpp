#pragma once
// Reading calibration flights with reader options (row rate, column order)
// and from a combined file (the dissertation's Appendix C1: pixels and GPS
// truth in one row). LoadFlights in calibrate.hpp is these with defaults.

#include <optional>
#include <string>
#include <vector>

#include "deptrack/calib/calibrate.hpp"
#include "deptrack/core/error.hpp"

namespace deptrack::calib {

struct FlightReadOptions {
  double row_rate = 0.0;             // io::SpreadRepeatedStamps; 0 = report repeats
  std::vector<std::string> columns;  // combined files: column order (empty = header/default)
};

// LoadFlights with options: the row rate applies to dissertation-layout
// track files. Reader warnings (what was spread) are appended to `warnings`.
std::vector<Flight> LoadFlights(const std::vector<FlightFiles>& files, const std::string& camera,
                                std::optional<double> geoid_separation_m,
                                const FlightReadOptions& options, std::vector<Diagnostic>* rejected,
                                std::vector<std::string>* warnings);

// One flight from a combined file: camera `camera`'s pixels ("master" or
// "remote") and the truth of the same rows. `summary`, when given, receives
// "FILE: N data rows, K used, M master detections" for the log.
// Throws InputError when the camera is not one of the file's.
Flight LoadCombinedFlight(const std::string& path, const std::string& camera,
                          std::optional<double> geoid_separation_m,
                          const FlightReadOptions& options, std::vector<Diagnostic>* rejected,
                          std::vector<std::string>* warnings, std::string* summary = nullptr);

}  // namespace deptrack::calib
