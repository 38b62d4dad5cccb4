#pragma once
// The landing-aid module's geometry (the NASA report "Machine-Vision Aids for
// Improved Flight Operations", 1996, chapters 3 and 6): the airport lighting
// model in the runway frame, the camera pose and its pinhole projection, and
// the six image shape features of the lights with their Jacobians.
//
// Runway frame (report §3.2), feet: origin at the runway threshold on the
// centreline, x along the centreline in the approach direction (the approach
// lights are at x < 0, the runway at x > 0), y to the right, z down. The
// camera sits at the aircraft's body origin with its axes along the body
// axes (the report's k = 0): x forward (the optic axis), y right, z down.
// Image: u to the right, v down, origin at the top-left corner (§3.4).
//
// Everything here is pure and thread-compatible.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

namespace deptrack::landing {

enum class LightKind {
  kApproachBar,     // the approach centreline bars (white)
  kCrossBar,        // the 1000 ft cross bar (white)
  kTerminatingBar,  // 200 ft from the threshold bar (red)
  kWingBar,         // 100 ft from the threshold bar (red)
  kThresholdBar,    // green
  kEdge,            // runway edge lights
  kCentreline,      // runway centreline lights
  kTouchdownZone,   // touchdown zone bars
  kExtra,           // surveyed lights given one by one
};
const char* LightKindName(LightKind k);

struct Light {
  Eigen::Vector3d p;  // runway frame, ft (z down: a light on a pedestal has z < 0)
  LightKind kind = LightKind::kExtra;
};

// The standard configuration-A approach lighting and the runway lighting of
// the report's §3.5.1, every spacing a key (config/landing.toml [lighting]).
struct LightingOptions {
  // Runway.
  double runway_length_ft = 8000.0;
  double edge_lights_half_width_ft = 100.0;  // edge lights at y = ±this (report Fig. 5.1)
  double edge_spacing_ft = 200.0;
  double centreline_first_ft = 75.0;
  double centreline_spacing_ft = 50.0;
  bool touchdown_zone = true;
  double tdz_first_ft = 100.0, tdz_last_ft = 3000.0, tdz_row_spacing_ft = 100.0;
  double tdz_inner_offset_ft = 30.0, tdz_light_spacing_ft = 5.0;
  int tdz_lights_per_side = 3;
  // Threshold bar: `threshold_bar_setback_ft` before the threshold, lights
  // `threshold_bar_spacing_ft` apart across the runway (edge to edge) and
  // `threshold_bar_extension_ft` beyond each edge light.
  double threshold_bar_setback_ft = 10.0;
  double threshold_bar_spacing_ft = 5.0;
  double threshold_bar_extension_ft = 45.0;
  // Approach lighting (configuration A; 0 bars turns it off).
  double approach_length_ft = 3000.0;
  double approach_bar_spacing_ft = 100.0;
  int approach_bar_lights = 5;
  double approach_bar_light_spacing_ft = 40.5 / 12.0;
  double crossbar_distance_ft = 1000.0;  // from the threshold
  int crossbar_lights_per_side = 8;
  double crossbar_light_spacing_ft = 5.0;
  double wing_bar_distance_ft = 100.0;         // from the threshold bar
  double terminating_bar_distance_ft = 200.0;  // from the threshold bar
  int terminating_side_lights = 3;             // per side, `crossbar_light_spacing_ft` apart
  double terminating_side_offset_ft = 25.0;    // inner side light from the centreline
  // Height of the approach lights' pedestals above the runway plane, ft
  // (positive up; the report's algorithms I–IV assume 0).
  double approach_light_height_ft = 0.0;
  // Lights added one by one (runway frame, ft).
  std::vector<Light> extra;
};

std::vector<Light> BuildLayout(const LightingOptions& o);

// Refuses a layout no algorithm can use, naming why: fewer than 8 lights,
// a non-finite coordinate, or all lights on one line (no width or no depth).
// `source` names where the layout came from, for the message.
void ValidateLayout(const std::vector<Light>& lights, const std::string& source);

// The camera (report Table 3.3: 512×512, f = 600 px, centre in the middle).
struct CameraIntrinsics {
  int width = 512, height = 512;
  double focal_px = 600.0;
  double uc = 256.0, vc = 256.0;
};

// Aircraft (= camera) pose in the runway frame: position ft, Euler angles rad.
struct Pose {
  Eigen::Vector3d x = Eigen::Vector3d::Zero();  // x_b, y_b, z_b (z down: height h = -z_b)
  double psi = 0.0, theta = 0.0, phi = 0.0;     // yaw, pitch, roll
};

// T_{c/i} of eq. (3.3): camera (= body) from runway.
Eigen::Matrix3d CameraFromRunway(double psi, double theta, double phi);
// Its partial derivatives by yaw, pitch and roll.
void CameraFromRunwayDerivatives(double psi, double theta, double phi, Eigen::Matrix3d& d_psi,
                                 Eigen::Matrix3d& d_theta, Eigen::Matrix3d& d_phi);

// Projection of one point (eqs. 3.7–3.9, 3.41–3.42); nullopt behind the
// camera (closer than 1 ft along the optic axis).
std::optional<Eigen::Vector2d> Project(const Pose& pose, const CameraIntrinsics& cam,
                                       const Eigen::Vector3d& p);
// The same with ∂(u, v)/∂(x_b, y_b, z_b, ψ, θ, φ) (eqs. 6.17–6.46).
std::optional<Eigen::Vector2d> ProjectWithJacobian(const Pose& pose, const CameraIntrinsics& cam,
                                                   const Eigen::Vector3d& p,
                                                   Eigen::Matrix<double, 2, 6>& jac);

// The pixel a point lands on (Table 3.3 step 5: ⌊u + ½⌋, ⌊v + ½⌋), and
// whether that pixel is on the sensor.
bool OnSensor(const CameraIntrinsics& cam, const Eigen::Vector2d& uv);

// Model lights that project onto the sensor at `pose`, with their image
// positions and Jacobians. Lights that would land on the same pixel are one
// image light, as in a synthetic image (Table 3.3 step 6) or a blob detector:
// merged into the mean of their projections (and Jacobians).
struct PredictedImage {
  std::vector<Eigen::Vector2d> uv;
  std::vector<Eigen::Matrix<double, 2, 6>> jac;
  std::vector<int> model_lights;       // how many model lights each image light merges
  std::vector<Eigen::Vector3d> world;  // the mean runway-frame position of each
};
// `margin_px` > 0 keeps only lights at least that far inside the sensor's
// edges (see InsideWindow).
PredictedImage PredictImage(const std::vector<Light>& lights, const Pose& pose,
                            const CameraIntrinsics& cam, double margin_px = 0.0);

// Whether an image position lies `margin_px` or more inside the sensor's
// edges (margin 0: on the sensor; a negative margin reaches beyond it).
bool InsideWindow(const CameraIntrinsics& cam, const Eigen::Vector2d& uv, double margin_px);

// The model lights and the image lights an algorithm compares. A light
// crossing the edge of the view (a whole bar of them at once, as the
// approach lights leave the bottom of the image) must be in both or in
// neither, or the two sets differ by a bar and the estimate jumps. The
// prediction at `pose` decides: model lights it puts `margin_px` or more
// inside the edges are kept; image lights well inside that window are
// kept, well outside dropped, and those within `gate_px` of its edge follow
// the predicted light nearest them (the report's §7.2: the predicted image
// guides the search for the lights).
struct LightSelection {
  std::vector<Light> model;
  std::vector<Eigen::Vector2d> image;
  std::vector<size_t> image_index;  // of each kept image light in the input
};
LightSelection SelectLights(const std::vector<Light>& lights, const Pose& pose,
                            const CameraIntrinsics& cam, const std::vector<Eigen::Vector2d>& image,
                            double margin_px, double gate_px);

// The six shape features of eqs. (6.3)–(6.8): mean u, mean v, mean distance
// from the image origin, and the spreads about the centroid at τ = 0°, 45°
// and 90° (σ_v, the diagonal, σ_u). Needs at least 2 lights.
using Features = Eigen::Matrix<double, 6, 1>;
Features ImageFeatures(const std::vector<Eigen::Vector2d>& uv);

// The features' Jacobian by the state, given each light's ∂(u,v)/∂state
// (eqs. 6.47–6.70); `jac` rows are the lights' 2×k blocks stacked. Returns
// nullopt where a spread is zero (its derivative is undefined).
std::optional<Eigen::MatrixXd> FeatureJacobian(const std::vector<Eigen::Vector2d>& uv,
                                               const std::vector<Eigen::MatrixXd>& jac);

// Covariance of the six features of `uv`, from
//  - the rounding of every coordinate to the pixel grid, variance
//    `rounding_var` (1/12 px² for a synthetic image): lights at the same
//    image row (column), as the lights of a bar are, round alike, so their
//    v (u) errors count once (ClusterIds), not as independent;
//  - independent noise of variance `noise_var` on every coordinate;
//  - when only some of the lights expected (`expected` > uv.size()) are
//    seen, the finite-population sampling of the features over the lights
//    (a jackknife over the seen ones, times 1 − seen/expected).
// The first two go through the exact derivatives by each light's (u, v);
// `weight` (empty: all 1) multiplies each light's share: a light whose
// image barely moves between frames keeps the same error for many frames,
// and a filter that took each frame's error as new would claim to average
// it away (see LightWeight).
Eigen::Matrix<double, 6, 6> FeatureCovariance(const std::vector<Eigen::Vector2d>& uv,
                                              double rounding_var, double noise_var,
                                              double expected,
                                              const std::vector<double>& weight = {});

// The variance multiplier of a light whose image moves `px_per_frame`
// pixels between frames: its quantisation (and blob-centroid) error stays
// correlated for about 1/motion frames, so each frame carries that much
// less new information; 1 for a light moving a pixel or more per frame, at
// most `max_frames`.
double LightWeight(double px_per_frame, double max_frames = 50.0);

// Groups of values closer than `tol` to their neighbour in sorted order:
// one id per value, ids 0…n−1.
std::vector<int> ClusterIds(const std::vector<double>& values, double tol);

}  // namespace deptrack::landing
