#pragma once
// relcam-calib's command line (the executable's main only forwards here), testable in-process.
//
//   relcam-calib rig CAPTURE_DIR --out CAL.yaml [options]     calibrate the head and the lens
//   relcam-calib verify CAPTURE_DIR [--threshold-mm T]        after moving the camera: is the
//                                                             optical centre on the axes now?
//   relcam-calib stitch CAPTURE_DIR --calibration CAL.yaml --out PANO.exr [--report R.json]
//                [--pto FILE.pto]                             the 4-pi panorama (stitch.h)

#include <ostream>
#include <string>
#include <vector>

namespace relcam::calib {

/// Runs the tool; `args` without the program name. Progress goes to `err`, results and the
/// plate advice to `out`. Returns the exit status (0 ok, 1 failure or verify failed, 2 usage).
int calibMain(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

}  // namespace relcam::calib
