#pragma once
// The one place that loads OpenGL entry points (glad, generated at build time).
#include <string>

#include "relcam/common/error.h"

namespace relcam::render::detail {

using ProcLoader = void* (*)(const char* name);
/// Loads GL 4.5 core functions for the current context through `loader`.
[[nodiscard]] Expected<void> loadGl(ProcLoader loader);
/// "renderer / version" of the current context.
[[nodiscard]] std::string glDescribe();

}  // namespace relcam::render::detail
