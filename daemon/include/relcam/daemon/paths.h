#pragma once
// Confinement of the paths a job names to the configured roots.
//
// A job path is refused when it is empty, has a ".." component, is absolute outside every
// root, or resolves (symlinks followed) outside its root. Relative paths are tried against
// each input root in order. What is returned is the resolved path, so a later check of the
// same string cannot be raced into a different file by swapping a symlink in between: callers
// open the returned path. (A root itself may be a symlink: it is resolved once, at load.)

#include <filesystem>
#include <string_view>
#include <vector>

#include "relcam/common/error.h"

namespace relcam::daemon {

struct Roots {
  std::vector<std::filesystem::path> inputs;  ///< directories jobs may read from
  std::filesystem::path output;               ///< directory job outputs go under

  /// Resolves every root (they must exist and be directories).
  [[nodiscard]] Expected<Roots> resolved() const;
};

/// Whether `p` equals `root` or lies below it, component by component (both lexically normal).
[[nodiscard]] bool isWithin(const std::filesystem::path& p, const std::filesystem::path& root);

enum class InputKind { kFile, kDirectory };

/// An existing regular file (or directory) named by a job, resolved inside one of the input
/// roots.
[[nodiscard]] Expected<std::filesystem::path> confineInput(std::string_view text,
                                                           const Roots& roots,
                                                           InputKind kind = InputKind::kFile);

}  // namespace relcam::daemon
