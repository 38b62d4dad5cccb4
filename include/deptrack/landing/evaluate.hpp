#pragma once
// Scoring the landing-aid algorithms the way the report does (its Tables
// 4.2–6.3 and 7.2): the lateral and vertical position error when the
// aircraft passes each category's decision height, against the FAA
// navigation accuracy requirements of its Table 3.2 — here over a Monte
// Carlo of approaches (median and 95th percentile of |error|), with the
// fraction of errors inside the filters' own 3σ.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "deptrack/landing/estimators.hpp"
#include "deptrack/landing/model.hpp"
#include "deptrack/landing/simulate.hpp"

namespace deptrack::landing {

struct Scenario {
  LightingOptions lighting;
  CameraIntrinsics camera;
  ApproachOptions approach;
  SensorOptions sensors;
  EstimatorOptions estimator;
  // The filters start this far from the truth: along-track, cross-track,
  // height (ft; report §4.1.1: 1000, 100, 100), at zero velocity.
  Eigen::Vector3d initial_error_ft{1000.0, 100.0, 100.0};
  // Algorithm VII's approach is flown at this yaw (report §6.3.1: −10°) and
  // its filter starts at zero yaw and pitch.
  double vii_yaw_deg = -10.0;
  // When set, the filters' noise model follows the sensors' (pixel σ, the
  // altimeter's and GPS's σ, the process noise), as it should; off only to
  // measure a mis-modelled filter.
  bool filters_match_sensors = true;
};

// The categories of Table 3.1 with the requirements of Table 3.2.
struct Category {
  const char* name;
  double decision_height_ft;  // 0: the last frame of the approach
  double lateral_ft, vertical_ft;
};
const std::array<Category, 4>& Categories();

// The report's own numbers (Tables 4.2–6.3), |error| ft per category, and
// its Table 7.2 verdicts. Algorithms I and II have two rows each (w2 = 0 and 1).
struct ReportRow {
  std::array<double, 4> lateral;
  std::optional<std::array<double, 4>> vertical;
  const char* table;
};
std::optional<ReportRow> ReportTable(Algorithm a, double w2);
std::array<bool, 4> ReportMeets(Algorithm a, double w2);

struct CategoryError {
  bool valid = false;
  double height_ft = 0.0;  // true height at the frame scored
  double lateral_ft = 0, vertical_ft = 0;
  double lateral_sigma_ft = 0, vertical_sigma_ft = 0;
};

struct RunResult {
  std::array<CategoryError, 4> at;
  int frames = 0, frames_without_update = 0;
  std::string first_note;
  std::vector<Estimate> track;   // when asked for
  std::vector<TrueState> truth;  // likewise
};

// The filters' options: the scenario's, their noise model following the
// sensors' and the approach's when `filters_match_sensors`.
EstimatorOptions FilterOptionsFor(const Scenario& s);

// One approach: simulate it with `seed` and run the algorithm over it.
RunResult RunApproach(Algorithm a, const Scenario& s, std::uint64_t seed, bool keep_track = false);

struct CategoryStats {
  int runs = 0;  // runs with a valid estimate at this category
  double lateral_median = 0, lateral_p95 = 0, vertical_median = 0, vertical_p95 = 0;
  double lateral_cover = 0, vertical_cover = 0;  // fraction of |e| ≤ 3σ
  bool meets = false;                            // p95 within the requirement
};
struct Summary {
  Algorithm algorithm = Algorithm::kI;
  double w2 = 0.0;
  bool iterated = false;  // V–VII with the iterated EKF
  int runs = 0;
  std::array<CategoryStats, 4> at;
  double frames_without_update = 0;  // fraction over all runs
};

// `runs` approaches with seeds first_seed, first_seed+1, … on `threads` threads.
Summary MonteCarlo(Algorithm a, const Scenario& s, int runs, std::uint64_t first_seed,
                   int threads = 1);

// The report's table form, measured beside the report's numbers.
std::string FormatSummary(const Summary& m, const Scenario& s);
// Table 7.2: which categories each algorithm meets, measured and reported.
std::string FormatCategoryTable(const std::vector<Summary>& all);
std::string SummaryJson(const std::vector<Summary>& all, const Scenario& s);

}  // namespace deptrack::landing
