#include "relcam/render/cube_map.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>

namespace relcam::render {

namespace {

// ---- OpenEXR's cube map (ImfEnvmap.h) --------------------------------------------------------

/// World direction from OpenEXR's environment frame, and back: world (x, y, z) = exr (z, x, y).
Vec3 worldFromExr(const Vec3& e) { return {e.z(), e.x(), e.y()}; }
Vec3 exrFromWorld(const Vec3& d) { return {d.y(), d.z(), d.x()}; }

/// A face position p in [0, N - 1] as a cube coordinate in [-1, 1] (pixel centres on the edges).
double exrCoord(double p, int n) { return n > 1 ? p / (n - 1) * 2.0 - 1.0 : 0.0; }

/// The OpenEXR direction at pixel (i, j) of face f (column, row within the face's block).
Vec3 exrFaceDirection(int f, double i, double j, int n) {
  const double m = n - 1;
  switch (f) {
    case 0: return {1.0, exrCoord(m - j, n), exrCoord(i, n)};
    case 1: return {-1.0, exrCoord(m - j, n), exrCoord(m - i, n)};
    case 2: return {exrCoord(i, n), 1.0, exrCoord(m - j, n)};
    case 3: return {exrCoord(i, n), -1.0, exrCoord(j, n)};
    case 4: return {exrCoord(m - i, n), exrCoord(m - j, n), 1.0};
    default: return {exrCoord(i, n), exrCoord(m - j, n), -1.0};
  }
}

/// The face and the pixel position (column, row within the face; centres at integers) of an
/// OpenEXR direction: ImfEnvmap's face choice (x, then y, then z on ties).
int exrFacePosition(const Vec3& e, int n, double& x, double& y) {
  const double ax = std::abs(e.x()), ay = std::abs(e.y()), az = std::abs(e.z());
  const double m = n - 1;
  auto pos = [&](double c, double a) { return (c / a + 1.0) * 0.5 * m; };
  if (ax >= ay && ax >= az) {
    const double px = pos(e.y(), ax), py = pos(e.z(), ax);
    if (e.x() > 0) {
      x = py, y = m - px;
      return 0;
    }
    x = m - py, y = m - px;
    return 1;
  }
  if (ay >= az) {
    const double px = pos(e.x(), ay), py = pos(e.z(), ay);
    x = px;
    y = e.y() > 0 ? m - py : py;
    return e.y() > 0 ? 2 : 3;
  }
  const double px = pos(e.x(), az), py = pos(e.y(), az);
  x = e.z() > 0 ? m - px : px;
  y = m - py;
  return e.z() > 0 ? 4 : 5;
}

// ---- The horizontal cross --------------------------------------------------------------------

struct CrossFace {
  int col, row;
  Vec3 centre, right, up;
};
// Middle row: left, front, right, back; the zenith above the front face, the nadir below it.
const std::array<CrossFace, 6>& crossFaces() {
  static const std::array<CrossFace, 6> faces = {{
      {1, 1, Vec3::UnitX(), -Vec3::UnitY(), Vec3::UnitZ()},   // front (yaw 0)
      {3, 1, -Vec3::UnitX(), Vec3::UnitY(), Vec3::UnitZ()},   // back (yaw 180)
      {0, 1, Vec3::UnitY(), Vec3::UnitX(), Vec3::UnitZ()},    // left (yaw -90)
      {2, 1, -Vec3::UnitY(), -Vec3::UnitX(), Vec3::UnitZ()},  // right (yaw 90)
      {1, 0, Vec3::UnitZ(), -Vec3::UnitY(), -Vec3::UnitX()},  // zenith
      {1, 2, -Vec3::UnitZ(), -Vec3::UnitY(), Vec3::UnitX()},  // nadir
  }};
  return faces;
}

/// The cross face a direction falls on: the largest component (x, then y, then z on ties).
const CrossFace& crossFaceOf(const Vec3& d) {
  const double ax = std::abs(d.x()), ay = std::abs(d.y()), az = std::abs(d.z());
  const auto& f = crossFaces();
  if (ax >= ay && ax >= az) return f[d.x() > 0 ? 0 : 1];
  if (ay >= az) return f[d.y() > 0 ? 2 : 3];
  return f[d.z() > 0 ? 4 : 5];
}

/// Bilinear sample of the n x n block at (x0, y0) of `img` at (x, y) (centres at integers),
/// clamped to the block.
Rgba sampleBlock(const Image& img, int x0, int y0, int n, double x, double y) {
  // A degenerate direction (zero or not finite) samples the block's corner, never UB.
  x = std::isfinite(x) ? std::clamp(x, 0.0, double(n - 1)) : 0.0;
  y = std::isfinite(y) ? std::clamp(y, 0.0, double(n - 1)) : 0.0;
  const int i0 = std::min(int(x), n - 1), j0 = std::min(int(y), n - 1);
  const int i1 = std::min(i0 + 1, n - 1), j1 = std::min(j0 + 1, n - 1);
  const float wx = float(x - i0), wy = float(y - j0);
  auto at = [&](int i, int j) { return Eigen::Map<const Rgba>(img.px(x0 + i, y0 + j)); };
  return (1 - wy) * ((1 - wx) * at(i0, j0) + wx * at(i1, j0)) +
         wy * ((1 - wx) * at(i0, j1) + wx * at(i1, j1));
}

}  // namespace

const char* panoramaLayoutName(PanoramaLayout layout) {
  switch (layout) {
    case PanoramaLayout::kEquirect: return "equirectangular";
    case PanoramaLayout::kExrCube: return "OpenEXR cube map";
    case PanoramaLayout::kHorizontalCross: return "horizontal cross";
  }
  return "?";
}

Expected<PanoramaLayout> panoramaLayoutOf(int width, int height) {
  if (width > 0 && height > 0) {
    if (width == 2 * height) return PanoramaLayout::kEquirect;
    if (height == 6 * width) return PanoramaLayout::kExrCube;
    if (width % 4 == 0 && 3 * width == 4 * height) return PanoramaLayout::kHorizontalCross;
  }
  return fail(
      ErrorCode::kInvalidArgument,
      fmt::format("{}x{} is not a panorama layout: equirectangular (width = 2 x height), "
                  "an OpenEXR cube map (height = 6 x width) or a horizontal cross (4N x 3N)",
                  width, height));
}

int cubeLayoutFaceSize(PanoramaLayout layout, int width, int height) {
  switch (layout) {
    case PanoramaLayout::kExrCube: return std::min(width, height / 6);
    case PanoramaLayout::kHorizontalCross: return std::min(width / 4, height / 3);
    default: return 0;
  }
}

Rgba sampleCubeLayout(const Image& img, PanoramaLayout layout, const Vec3& d) {
  const int n = cubeLayoutFaceSize(layout, img.width, img.height);
  if (n <= 0) return Rgba::Zero();
  if (layout == PanoramaLayout::kExrCube) {
    double x = 0, y = 0;
    const int f = exrFacePosition(exrFromWorld(d), n, x, y);
    return sampleBlock(img, 0, f * n, n, x, y);
  }
  const CrossFace& f = crossFaceOf(d);
  const double c = d.dot(f.centre);
  const double s = (d.dot(f.right) / c + 1.0) * 0.5, t = (1.0 - d.dot(f.up) / c) * 0.5;
  return sampleBlock(img, f.col * n, f.row * n, n, s * n - 0.5, t * n - 0.5);
}

std::optional<Vec3> cubeLayoutDirection(PanoramaLayout layout, int n, int x, int y) {
  if (layout == PanoramaLayout::kExrCube) {
    if (n <= 0 || x < 0 || x >= n || y < 0 || y >= 6 * n) return std::nullopt;
    return worldFromExr(exrFaceDirection(y / n, x, y % n, n)).normalized();
  }
  if (layout != PanoramaLayout::kHorizontalCross || n <= 0) return std::nullopt;
  for (const CrossFace& f : crossFaces()) {
    if (x / n != f.col || y / n != f.row || x < 0 || y < 0) continue;
    const double s = (x % n + 0.5) / n, t = (y % n + 0.5) / n;
    return (f.centre + (2.0 * s - 1.0) * f.right + (1.0 - 2.0 * t) * f.up).normalized();
  }
  return std::nullopt;
}

CubeFaces cubeFromLayout(const Image& image, PanoramaLayout layout, int face_size) {
  return cubeFromFunction(face_size,
                          [&](const Vec3& d) { return sampleCubeLayout(image, layout, d); });
}

CubeFaces cubeFromLayout(const Image& image, PanoramaLayout layout) {
  return cubeFromLayout(image, layout, cubeLayoutFaceSize(layout, image.width, image.height));
}

Image cubeLayoutFromFunction(PanoramaLayout layout, int n,
                             const std::function<Rgba(const Vec3&)>& fn) {
  Image img = layout == PanoramaLayout::kExrCube ? Image(n, 6 * n) : Image(4 * n, 3 * n);
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x) {
      if (const auto d = cubeLayoutDirection(layout, n, x, y)) {
        const Rgba c = fn(*d);
        std::copy(c.data(), c.data() + 4, img.px(x, y));
      }
    }
  }
  return img;
}

}  // namespace relcam::render
