#pragma once
// The seven runway-relative position algorithms of the NASA report:
//  I, II   parameter optimisation (envelope matching, ch. 4): I with the
//          altitude known, II estimating it by Newton-Raphson;
//  III, IV feature correspondence (the lights ordered by coordinate, ch. 5):
//          III with the altitude known, IV by least squares;
//          each of I–IV feeds a six-state Kalman filter (Appendix B);
//  V       a Kalman filter on the six image shape features (§6.1);
//  VI      V with GPS position and GPS bias states (§6.2);
//  VII     V with yaw, pitch and their rates as states (§6.3), optionally
//          an iterated EKF (the report's §7.3 future work).
//
// Every measurement covariance is derived, not tuned: the pixel noise
// (quantisation, 1/12 px², plus any Gaussian noise assumed) and the
// altimeter's and GPS's σ propagated through each algorithm, plus the
// sampling variance of lights not detected. Thread-compatible.

#include <Eigen/Core>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "deptrack/landing/model.hpp"
#include "deptrack/landing/simulate.hpp"

namespace deptrack::landing {

enum class Algorithm { kI = 1, kII, kIII, kIV, kV, kVI, kVII };
const char* AlgorithmName(Algorithm a);  // "I" … "VII"
bool EstimatesHeight(Algorithm a);       // I and III take it from the altimeter

struct EstimatorOptions {
  double w1 = 1.0, w2 = 0.0;  // I and II: weights of the near and far envelope ends
  bool iterated = false;      // V–VII: relinearise the update (iterated EKF)
  int iterations = 8;
  // Pixel noise the filters assume on each light, besides quantisation.
  double pixel_sigma_px = 0.0;
  bool quantised = true;
  // Process noise (match the approach's; a filter tuned by hand has no honest σ).
  double accel_psd = 0.01;          // ft²/s³
  double angular_accel_psd = 1e-4;  // deg²/s³
  double altimeter_sigma_ft = 1.0;
  double gps_sigma_ft = 9.84;
  double gps_bias_sigma_ft = 189.4;  // prior σ of each bias component (±100 m uniform)
  // Prior σ of the initial state.
  Eigen::Vector3d initial_position_sigma_ft{1000.0, 100.0, 100.0};
  double initial_velocity_sigma_fps = 250.0;
  double initial_yaw_sigma_deg = 15.0;
  double initial_pitch_sigma_deg = 5.0;
  double initial_rate_sigma_dps = 1.0;
};

// The filter's starting point (for VI the first GPS fix replaces position).
struct InitialGuess {
  Eigen::Vector3d pos = Eigen::Vector3d::Zero();
  Eigen::Vector3d vel = Eigen::Vector3d::Zero();
  double psi = 0.0, theta = 0.0;  // VII
};

struct Estimate {
  double t_s = 0.0;
  Eigen::Vector3d pos = Eigen::Vector3d::Zero();
  Eigen::Vector3d vel = Eigen::Vector3d::Zero();
  Eigen::Matrix3d pos_cov = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d vel_cov = Eigen::Matrix3d::Zero();
  std::optional<Eigen::Vector3d> gps_bias;        // VI
  std::optional<Eigen::Vector4d> attitude;        // VII: ψ, θ, r, q (rad, rad/s)
  std::optional<Eigen::Vector4d> attitude_sigma;  // VII
  bool image_used = false;                        // this frame's lights updated the estimate
  std::string note;                               // why not, when not
  int image_lights = 0, model_lights = 0;
};

class Estimator {
 public:
  virtual ~Estimator() = default;
  virtual Estimate Step(const Frame& f) = 0;
};

std::unique_ptr<Estimator> MakeEstimator(Algorithm a, const std::vector<Light>& layout,
                                         const CameraIntrinsics& cam, const EstimatorOptions& o,
                                         const InitialGuess& init);

// One image's position fix by algorithms I–IV (exposed for tests): the
// model lights in view (the adapted model), the image lights, the measured
// attitude, and for I and III the altimeter, for II the starting guess.
struct FixInput {
  std::vector<Eigen::Vector3d> model;
  std::vector<Eigen::Vector2d> image;
  double psi = 0, theta = 0, phi = 0;
  CameraIntrinsics cam;
  double altitude_ft = 0.0, altitude_var = 1.0;
  Eigen::Vector3d guess = Eigen::Vector3d::Zero();
  // Pixel-grid rounding (px²; lights of one image row round alike) and
  // independent noise on each coordinate (px²).
  double rounding_var = 1.0 / 12.0;
  double noise_var = 0.0;
  // Per image light, its pixel variance multiplier (LightWeight); empty: 1.
  std::vector<double> light_weight;
  double w1 = 1.0, w2 = 0.0;
};
struct PositionFix {
  Eigen::Vector3d pos = Eigen::Vector3d::Zero();  // x_b, y_b, z_b (z_b = −h)
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
};
// nullopt with `why` set when the image cannot give a fix (too few lights
// below the horizon, a degenerate spread).
std::optional<PositionFix> PositionFixFor(Algorithm a, const FixInput& in, std::string* why);

}  // namespace deptrack::landing
