#pragma once
// The one place that loads OpenGL entry points (glad, generated at build time).
#include <string>

#include "relcam/common/error.h"

namespace relcam::render::detail {

using ProcLoader = void* (*)(const char* name);
/// Loads GL 4.5 core functions for the current context through `loader`.
[[nodiscard]] Expected<void> loadGl(ProcLoader loader);
/// The same, only when the functions loaded now came through another loader: contexts of
/// different libraries (OSMesa's own dispatch, libglvnd's EGL) hand out different entry points,
/// so switching between them reloads; switching between two contexts of one library costs
/// nothing.
[[nodiscard]] Expected<void> useGl(ProcLoader loader);

/// Releases whatever context of one library is current on this thread.
using ReleaseCurrent = void (*)();
/// Call before making a context of the library that `loader` belongs to current. OSMesa and
/// Mesa's EGL driver share libglapi's current context, so a context of the other library that
/// is still current is released first (its `release`, recorded by its own enterLibrary call):
/// each library then binds from a clean state instead of finding its context "already
/// current" while the other library's dispatch is installed.
void enterLibrary(ProcLoader loader, ReleaseCurrent release);
/// "renderer / version" of the current context.
[[nodiscard]] std::string glDescribe();

}  // namespace relcam::render::detail
