#pragma once
// Panoramas: equirectangular images (common/sphere.h orientation), their sampling, conversion to
// the six faces of an OpenGL cube map, and procedural test panoramas.

#include <array>
#include <filesystem>
#include <functional>
#include <memory>

#include "relcam/common/sphere.h"
#include "relcam/render/image.h"

namespace relcam::render {

using Rgba = Eigen::Vector4f;

/// Bilinear sample of an equirectangular image at a world direction (u wraps, v clamps).
[[nodiscard]] Rgba sampleEquirect(const Image& equirect, const Vec3& direction);

/// A panorama file (any format loadImage reads) as linear RGB of the world direction, bilinear:
/// the far environment a simulated camera photographs (rig::Environment has this signature).
[[nodiscard]] Expected<std::function<Eigen::Vector3f(const Eigen::Vector3d&)>> panoramaEnvironment(
    const std::filesystem::path& path);

/// Cube-map faces in OpenGL order (+X, -X, +Y, -Y, +Z, -Z) and orientation (row 0 = t = 0),
/// indexed by world directions: sampling the cube map with direction d returns the panorama
/// at d. `face_size` texels a side.
using CubeFaces = std::array<Image, 6>;

/// World direction through face `face`, texel coordinates (s, t) in [0, 1] (GL face layout).
[[nodiscard]] Vec3 cubeFaceDirection(int face, double s, double t);

/// Faces resampled from an equirectangular image (2x2 supersampled bilinear per texel).
[[nodiscard]] CubeFaces cubeFromEquirect(const Image& equirect, int face_size);
/// Faces whose texels take `fn` of their centre direction (exact procedural content).
[[nodiscard]] CubeFaces cubeFromFunction(int face_size, const std::function<Rgba(const Vec3&)>& fn);

/// Bilinear sample of cube faces at a world direction, as GL_LINEAR on level 0 does it (texel
/// centres at (i + 0.5) / n; clamped at face edges rather than filtered across them).
[[nodiscard]] Rgba sampleCube(const CubeFaces& faces, const Vec3& direction);

/// Face size matching an equirectangular width at the equator: width / 4.
[[nodiscard]] inline int cubeFaceSizeFor(int equirect_width) {
  return std::max(1, equirect_width / 4);
}

/// The latitude-longitude test grid: dark background, lines every `spacing_deg` with a
/// Gaussian cross-section of `line_sigma_deg`; meridians are coloured by their yaw (red grows
/// with yaw east of 0, blue west), parallels green, and three great circles tilted 30, 60 and
/// 80 deg from the equator through yaw 0 are white.
struct GridSpec {
  double spacing_deg = 10.0, line_sigma_deg = 0.08;
  bool tilted_circles = true;
};
[[nodiscard]] Rgba gridColour(const Vec3& direction, const GridSpec& spec);
/// The grid as an equirectangular image `width` wide, each texel the mean of N x N samples
/// (N = `samples_per_axis`; 1: its centre), rows on all cores.
[[nodiscard]] Image makeGridPanorama(int width, const GridSpec& spec = {},
                                     int samples_per_axis = 1);

/// Panorama whose RGB is the world direction itself (x, y, z) and alpha 1: rendering it reads
/// off the source direction of every pixel, for geometry tests.
[[nodiscard]] inline Rgba directionColour(const Vec3& d) {
  return {float(d.x()), float(d.y()), float(d.z()), 1.0f};
}

/// Downsamples by a factor of 2 (box filter; odd sizes drop the last row/column).
[[nodiscard]] Image halve(const Image& image);

}  // namespace relcam::render
