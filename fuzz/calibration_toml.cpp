// Calibration file (TOML) → camera::CalibrationFromToml.
#include "deptrack/camera/calibration_file.hpp"
#include "fuzz_target.hpp"

DEPTRACK_FUZZ_TARGET(calibration_toml) {
  (void)deptrack::camera::CalibrationFromToml(text, "fuzz.toml");
}
