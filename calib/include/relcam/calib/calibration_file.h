#pragma once
// The rig calibration file (docs/calib.md): YAML, written atomically, read strictly
// (common/yaml.h: unknown keys, duplicates, aliases and wrong types are errors with
// file:line:column). Every later stitch reads it.
//
//   format: relcam.rig-calibration
//   schema_version: 1
//   image: {width: W, height: H}
//   lens:
//     model: brown-conrady | fisheye
//     fx: {value: V, std: S}          a parameter: std (estimated), fixed: true (held), or
//     k3: {value: V, fixed: true}     unobservable: true (free, but the data did not fix it)
//     ...                             (fisheye: f cx cy k1..k4, and max_theta_deg: NUMBER)
//   kinematics:                       the 16 parameters of rig/kinematics.h, named as
//     camera_offset_x_mm: {value: V, std: S}      kinematicParamNames()
//     ...
//   residuals: {rms_px, median_px, max_px, observations, outliers, tracks, shots}
//   diagnostics: [STRING, ...]        what the calibration found wrong with its input

#include <filesystem>
#include <string>

#include "relcam/calib/rig_calibration.h"
#include "relcam/common/error.h"

namespace relcam::calib {

inline constexpr const char* kCalibrationFormat = "relcam.rig-calibration";
inline constexpr int kCalibrationSchemaVersion = 1;

[[nodiscard]] std::string calibrationToYaml(const RigCalibration& cal);
[[nodiscard]] Expected<void> writeCalibration(const std::filesystem::path& path,
                                              const RigCalibration& cal);
/// `name` labels the text in messages.
[[nodiscard]] Expected<RigCalibration> calibrationFromYaml(std::string_view text, std::string name);
[[nodiscard]] Expected<RigCalibration> readCalibration(const std::filesystem::path& path);

}  // namespace relcam::calib
