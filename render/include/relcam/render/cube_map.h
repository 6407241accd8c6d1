#pragma once
// Cube-map panorama files: the two layouts a panorama file may have besides the equirectangular
// 2:1 (docs/renderer.md, "Panorama files").
//
// - OpenEXR's cube map (the `envmap = cube` of ImfEnvmap.h): N x 6N, the faces +X, -X, +Y, -Y,
//   +Z, -Z of OpenEXR's environment frame stacked top to bottom, each oriented as that header's
//   diagrams show, pixel centres on the cube's edges (position 0 and N - 1 are the face's
//   borders). OpenEXR's frame is y up and latitude-longitude maps centred on +z with +x a quarter
//   turn to the left, so the same scene's latitude-longitude map is our equirectangular image
//   pixel for pixel when world (x, y, z) = OpenEXR (z, x, y).
// - The horizontal cross: 4N x 3N, the middle row left, front, right and back (yaw -90, 0, 90,
//   180) seen from inside with the zenith up, the zenith face above the front one and the nadir
//   face below it, each joined to the front along the shared edge (the unfolded cube), pixel
//   centres at (i + 0.5) / N as in any image. Cells outside the cross are ignored.
//
// Either becomes CubeFaces (GL order and orientation in world axes, panorama.h) for the
// renderer; the writers are the exact inverses for exports and tests.

#include <functional>
#include <optional>

#include "relcam/common/error.h"
#include "relcam/render/image.h"
#include "relcam/render/panorama.h"

namespace relcam::render {

enum class PanoramaLayout {
  kEquirect,         ///< 2N x N
  kExrCube,          ///< N x 6N
  kHorizontalCross,  ///< 4N x 3N
};

[[nodiscard]] const char* panoramaLayoutName(PanoramaLayout layout);

/// The layout an image of this size has, or kInvalidArgument naming the sizes accepted.
[[nodiscard]] Expected<PanoramaLayout> panoramaLayoutOf(int width, int height);

/// The face size (N) of a cube-map layout of this size (0 for an equirectangular one).
[[nodiscard]] int cubeLayoutFaceSize(PanoramaLayout layout, int width, int height);

/// Bilinear sample of a cube-map file's image at a world direction, within the face the
/// direction falls on (clamped at its borders).
[[nodiscard]] Rgba sampleCubeLayout(const Image& image, PanoramaLayout layout, const Vec3& d);

/// The world direction (unit) at a pixel centre (x, y) of a cube-map file's image; for the
/// cross, nullopt outside its six cells.
[[nodiscard]] std::optional<Vec3> cubeLayoutDirection(PanoramaLayout layout, int face_size, int x,
                                                      int y);

/// The renderer's faces, `face_size` a side, sampled from a cube-map file's image.
[[nodiscard]] CubeFaces cubeFromLayout(const Image& image, PanoramaLayout layout, int face_size);
/// The same at the file's own face size.
[[nodiscard]] CubeFaces cubeFromLayout(const Image& image, PanoramaLayout layout);

/// A cube-map file's image, N = `face_size`, whose pixels take `fn` of their direction (cells
/// outside the cross: transparent black).
[[nodiscard]] Image cubeLayoutFromFunction(PanoramaLayout layout, int face_size,
                                           const std::function<Rgba(const Vec3&)>& fn);

}  // namespace relcam::render
