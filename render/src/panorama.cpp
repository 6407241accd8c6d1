#include "relcam/render/panorama.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <thread>
#include <vector>

#include "relcam/render/cube_map.h"

namespace relcam::render {

Rgba sampleEquirect(const Image& img, const Vec3& direction) {
  const Eigen::Vector2d uv = equirectFromDirection(direction);
  const double x = uv.x() * img.width - 0.5, y = uv.y() * img.height - 0.5;
  const double fx = std::floor(x), fy = std::floor(y);
  const double tx = x - fx, ty = y - fy;
  auto wrap = [&](long i) {
    i %= img.width;
    return int(i < 0 ? i + img.width : i);
  };
  auto clampy = [&](long j) { return int(std::clamp<long>(j, 0, img.height - 1)); };
  const int x0 = wrap(long(fx)), x1 = wrap(long(fx) + 1);
  const int y0 = clampy(long(fy)), y1 = clampy(long(fy) + 1);
  auto at = [&](int xi, int yi) { return Eigen::Map<const Rgba>(img.px(xi, yi)); };
  const float wx = float(tx), wy = float(ty);
  return (1 - wy) * ((1 - wx) * at(x0, y0) + wx * at(x1, y0)) +
         wy * ((1 - wx) * at(x0, y1) + wx * at(x1, y1));
}

Expected<std::function<Eigen::Vector3f(const Eigen::Vector3d&)>> panoramaEnvironment(
    const std::filesystem::path& path) {
  auto img = loadImage(path);
  if (!img) return std::unexpected(img.error());
  // A cube-map file (cube_map.h) by its shape; anything else is read as equirectangular.
  const auto layout = panoramaLayoutOf(img->width, img->height);
  if (layout && *layout != PanoramaLayout::kEquirect) {
    auto faces = std::make_shared<const CubeFaces>(cubeFromLayout(*img, *layout));
    return [faces](const Eigen::Vector3d& d) -> Eigen::Vector3f {
      return sampleCube(*faces, d).head<3>();
    };
  }
  auto shared = std::make_shared<const Image>(std::move(*img));
  return [shared](const Eigen::Vector3d& d) -> Eigen::Vector3f {
    return sampleEquirect(*shared, d).head<3>();
  };
}

Vec3 cubeFaceDirection(int face, double s, double t) {
  const double sc = 2.0 * s - 1.0, tc = 2.0 * t - 1.0;
  Vec3 r;
  switch (face) {
    case 0: r = {1.0, -tc, -sc}; break;
    case 1: r = {-1.0, -tc, sc}; break;
    case 2: r = {sc, 1.0, tc}; break;
    case 3: r = {sc, -1.0, -tc}; break;
    case 4: r = {sc, -tc, 1.0}; break;
    default: r = {-sc, -tc, -1.0}; break;
  }
  return r.normalized();
}

namespace {

/// Where direction `d` falls on the cube of n-texel faces: the face (the GL specification's
/// cube-map table) and texel coordinates (texel i's centre at i).
struct FacePosition {
  int face = 0;
  double x = 0, y = 0;
};

FacePosition facePosition(const Vec3& d, int n) {
  const double ax = std::abs(d.x()), ay = std::abs(d.y()), az = std::abs(d.z());
  FacePosition p;
  double sc, tc, ma;
  if (ax >= ay && ax >= az) {
    p.face = d.x() > 0 ? 0 : 1;
    ma = ax;
    sc = d.x() > 0 ? -d.z() : d.z();
    tc = -d.y();
  } else if (ay >= az) {
    p.face = d.y() > 0 ? 2 : 3;
    ma = ay;
    sc = d.x();
    tc = d.y() > 0 ? d.z() : -d.z();
  } else {
    p.face = d.z() > 0 ? 4 : 5;
    ma = az;
    sc = d.z() > 0 ? d.x() : -d.x();
    tc = -d.y();
  }
  p.x = (sc / ma + 1.0) * 0.5 * n - 0.5;
  p.y = (tc / ma + 1.0) * 0.5 * n - 0.5;
  // A degenerate direction (zero or not finite) samples a corner, never UB.
  if (!std::isfinite(p.x) || !std::isfinite(p.y)) p.x = p.y = 0.0;
  return p;
}

/// Bilinear within one face, clamped at its edges.
Rgba faceBilinear(const Image& img, double x, double y) {
  const int n = img.width;
  x = std::clamp(x, 0.0, double(n - 1));
  y = std::clamp(y, 0.0, double(n - 1));
  const int i0 = std::min(int(x), n - 1), j0 = std::min(int(y), n - 1);
  const int i1 = std::min(i0 + 1, n - 1), j1 = std::min(j0 + 1, n - 1);
  const float wx = float(x - i0), wy = float(y - j0);
  auto at = [&](int i, int j) { return Eigen::Map<const Rgba>(img.px(i, j)); };
  return (1 - wy) * ((1 - wx) * at(i0, j0) + wx * at(i1, j0)) +
         wy * ((1 - wx) * at(i0, j1) + wx * at(i1, j1));
}

}  // namespace

Rgba sampleCube(const CubeFaces& faces, const Vec3& d) {
  const int n = faces[0].width;
  const FacePosition p = facePosition(d, n);
  const Image& img = faces[std::size_t(p.face)];
  const double fx = std::floor(p.x), fy = std::floor(p.y);
  const float wx = float(p.x - fx), wy = float(p.y - fy);
  // Seamless, as GL_TEXTURE_CUBE_MAP_SEAMLESS: a tap beyond the face's edge is the neighbouring
  // face's value at that tap's place on this face's plane extended (bilinear there, which lies
  // within a texel of the neighbour's edge), so interpolation stays second order up to the
  // edges and the CPU reference agrees with the GL backend there.
  auto inFace = [&](long k) { return k >= 0 && k < n; };
  auto edgeTap = [&](long i, long j) -> Rgba {
    if (inFace(i) && inFace(j)) return Eigen::Map<const Rgba>(img.px(int(i), int(j)));
    const Vec3 e = cubeFaceDirection(p.face, (double(i) + 0.5) / n, (double(j) + 0.5) / n);
    const FacePosition q = facePosition(e, n);
    return faceBilinear(faces[std::size_t(q.face)], q.x, q.y);
  };
  // A tap beyond two edges at once (a corner's) would land on a neighbour's edge, where that
  // face's bilinear clamps half a texel: first order. It is completed from its three
  // neighbours instead (the 2x2's parallelogram, exact for a linear scene, so second order),
  // kept non-negative and its coverage within [0, 1] where the scene is not smooth.
  auto tap = [&](long i, long j) -> Rgba {
    if (inFace(i) || inFace(j)) return edgeTap(i, j);
    const long ii = std::clamp(i, 0L, long(n - 1)), jj = std::clamp(j, 0L, long(n - 1));
    Rgba c = edgeTap(i, jj) + edgeTap(ii, j) - edgeTap(ii, jj);
    c = c.cwiseMax(0.0f);
    c[3] = std::min(c[3], 1.0f);
    return c;
  };
  const long i0 = long(fx), j0 = long(fy);
  return (1 - wy) * ((1 - wx) * tap(i0, j0) + wx * tap(i0 + 1, j0)) +
         wy * ((1 - wx) * tap(i0, j0 + 1) + wx * tap(i0 + 1, j0 + 1));
}

CubeFaces cubeFromFunction(int n, const std::function<Rgba(const Vec3&)>& fn) {
  CubeFaces faces;
  for (int f = 0; f < 6; ++f) {
    faces[f] = Image(n, n);
    for (int j = 0; j < n; ++j) {
      for (int i = 0; i < n; ++i) {
        const Rgba c = fn(cubeFaceDirection(f, (i + 0.5) / n, (j + 0.5) / n));
        std::copy(c.data(), c.data() + 4, faces[f].px(i, j));
      }
    }
  }
  return faces;
}

CubeFaces cubeFromEquirect(const Image& equirect, int n) {
  CubeFaces faces;
  for (int f = 0; f < 6; ++f) {
    faces[f] = Image(n, n);
    for (int j = 0; j < n; ++j) {
      for (int i = 0; i < n; ++i) {
        Rgba sum = Rgba::Zero();
        for (int k = 0; k < 4; ++k) {
          const double s = (i + 0.25 + 0.5 * (k & 1)) / n, t = (j + 0.25 + 0.5 * (k >> 1)) / n;
          sum += sampleEquirect(equirect, cubeFaceDirection(f, s, t));
        }
        sum *= 0.25f;
        std::copy(sum.data(), sum.data() + 4, faces[f].px(i, j));
      }
    }
  }
  return faces;
}

Rgba gridColour(const Vec3& d, const GridSpec& spec) {
  constexpr double kPi = std::numbers::pi;
  const double step = degToRad(spec.spacing_deg), sigma = degToRad(spec.line_sigma_deg);
  const YawPitch yp = yawPitchFromDirection(d);
  auto line = [&](double dist) { return std::exp(-0.5 * (dist / sigma) * (dist / sigma)); };
  // Meridian: the plane through the poles at yaw_k; distance asin(|d . normal|).
  const double k = std::round(yp.yaw / step);
  const double yaw_k = k * step;
  const Vec3 normal(std::sin(yaw_k), std::cos(yaw_k), 0.0);  // normal of the meridian plane
  const double dm = std::asin(std::min(1.0, std::abs(d.normalized().dot(normal))));
  // Fade meridians near the poles, where they converge (avoid a solid cap).
  const double meridian = line(dm) * std::min(1.0, std::cos(yp.pitch) / std::sin(4 * sigma));
  const double dp = std::abs(yp.pitch - std::round(yp.pitch / step) * step);
  const double parallel = line(dp);
  double circle = 0.0;
  if (spec.tilted_circles) {
    for (double tilt : {30.0, 60.0, 80.0}) {
      const double t = degToRad(tilt);
      const Vec3 n(0.0, -std::sin(t), std::cos(t));  // great circle through yaw 0 and 180
      circle = std::max(circle, line(std::asin(std::min(1.0, std::abs(d.normalized().dot(n))))));
    }
  }
  const double east = std::clamp(0.5 + yaw_k / (2 * kPi), 0.0, 1.0);
  Rgba c(0.05f, 0.05f, 0.05f, 1.0f);
  c.x() += float(meridian * (0.2 + 0.8 * east) + circle);
  c.y() += float(parallel + circle);
  c.z() += float(meridian * (0.2 + 0.8 * (1.0 - east)) + circle);
  return c;
}

Image makeGridPanorama(int width, const GridSpec& spec, int samples_per_axis) {
  const int height = std::max(1, width / 2), n = std::max(1, samples_per_axis);
  Image img(width, height);
  auto rows = [&](int j0, int j1) {
    for (int j = j0; j < j1; ++j) {
      for (int i = 0; i < width; ++i) {
        Rgba c = Rgba::Zero();
        for (int sy = 0; sy < n; ++sy) {
          for (int sx = 0; sx < n; ++sx) {
            c += gridColour(
                directionFromEquirect((i + (sx + 0.5) / n) / width, (j + (sy + 0.5) / n) / height),
                spec);
          }
        }
        c /= float(n * n);
        std::copy(c.data(), c.data() + 4, img.px(i, j));
      }
    }
  };
  {
    const int threads = std::clamp(int(std::thread::hardware_concurrency()), 1, height);
    std::vector<std::jthread> pool;  // joined at the end of this block, before `img` moves
    for (int t = 0; t < threads; ++t) {
      pool.emplace_back(rows, height * t / threads, height * (t + 1) / threads);
    }
  }
  return img;
}

Image halve(const Image& image) {
  Image out(std::max(1, image.width / 2), std::max(1, image.height / 2));
  for (int j = 0; j < out.height; ++j) {
    for (int i = 0; i < out.width; ++i) {
      for (int c = 0; c < 4; ++c) {
        const int x = std::min(2 * i, image.width - 1), y = std::min(2 * j, image.height - 1);
        const int x1 = std::min(x + 1, image.width - 1), y1 = std::min(y + 1, image.height - 1);
        out.px(i, j)[c] = 0.25f * (image.px(x, y)[c] + image.px(x1, y)[c] + image.px(x, y1)[c] +
                                   image.px(x1, y1)[c]);
      }
    }
  }
  return out;
}

}  // namespace relcam::render
