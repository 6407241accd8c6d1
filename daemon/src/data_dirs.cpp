#include "data_dirs.h"

#include <system_error>

namespace relcam::cli::detail {

DataDirs dataDirsFor(const std::filesystem::path& executable) {
  std::error_code ec;
  const auto share = executable.parent_path().parent_path() / "share/relcam";
  if (!executable.empty() && std::filesystem::is_regular_file(share / "panoramas/city.exr", ec)) {
    return {share, share, share / "panoramas/city.exr"};
  }
  return {RELCAM_DATA_DIR, RELCAM_CONFIG_DIR, RELCAM_DEFAULT_PANORAMA};
}

const DataDirs& dataDirs() {
  static const DataDirs dirs = [] {
    std::error_code ec;
    return dataDirsFor(std::filesystem::read_symlink("/proc/self/exe", ec));
  }();
  return dirs;
}

}  // namespace relcam::cli::detail
