#pragma once
// Where relcam finds its bundled data: the panoramas, the simulated rigs and their
// calibrations. An installed relcam (make install, the .deb) uses PREFIX/share/relcam beside
// its executable (PREFIX/bin/relcam); a build tree uses the source tree's data/ and config/.
#include <filesystem>

namespace relcam::cli::detail {

struct DataDirs {
  std::filesystem::path data;              ///< holds panoramas/ (an input root of relcam run)
  std::filesystem::path config;            ///< holds the rig configurations and calibration/
  std::filesystem::path default_panorama;  ///< panoramas/city.exr
};

/// PREFIX/share/relcam when relcam runs from PREFIX/bin and that holds panoramas/city.exr,
/// else the source tree's data/ and config/ (compiled in).
[[nodiscard]] const DataDirs& dataDirs();

/// The rule dataDirs() applies, for a given executable path (tests).
[[nodiscard]] DataDirs dataDirsFor(const std::filesystem::path& executable);

}  // namespace relcam::cli::detail
