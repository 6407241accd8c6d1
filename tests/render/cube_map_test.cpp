// Cube-map panorama files (render/cube_map.h): the layouts by shape, OpenEXR's cube map against
// the corner labels of ImfEnvmap.h's diagrams, the horizontal cross against the unfolded cube,
// writers and samplers as inverses, and a cube-map file rendering the same frame as the
// equirectangular file of the same scene.
#include "relcam/render/cube_map.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "relcam/render/pipeline.h"
#include "support/temp_dir.h"

namespace relcam::render {
namespace {

using physics::MetricParams;

Vec3 v(double x, double y, double z) { return Vec3(x, y, z).normalized(); }

void expectDirection(PanoramaLayout layout, int n, int x, int y, const Vec3& want,
                     double tol = 1e-12) {
  const auto d = cubeLayoutDirection(layout, n, x, y);
  ASSERT_TRUE(d.has_value()) << x << "," << y;
  EXPECT_LT((*d - want).norm(), tol) << panoramaLayoutName(layout) << " pixel " << x << "," << y
                                     << ": " << d->transpose() << " want " << want.transpose();
}

TEST(CubeMap, LayoutsByShape) {
  EXPECT_EQ(*panoramaLayoutOf(2048, 1024), PanoramaLayout::kEquirect);
  EXPECT_EQ(*panoramaLayoutOf(512, 3072), PanoramaLayout::kExrCube);
  EXPECT_EQ(*panoramaLayoutOf(2048, 1536), PanoramaLayout::kHorizontalCross);
  EXPECT_EQ(cubeLayoutFaceSize(PanoramaLayout::kExrCube, 512, 3072), 512);
  EXPECT_EQ(cubeLayoutFaceSize(PanoramaLayout::kHorizontalCross, 2048, 1536), 512);
  for (auto [w, h] : {std::pair{300, 200}, {6, 1}, {0, 0}, {1536, 2048}, {2046, 1534}}) {
    auto l = panoramaLayoutOf(w, h);
    ASSERT_FALSE(l.has_value()) << w << "x" << h;
    EXPECT_NE(l.error().message.find("is not a panorama layout"), std::string::npos);
  }
}

// ImfEnvmap.h numbers the cube's corners 0..7 with x in bit 0, y in bit 1, z in bit 2 (its 3D
// sketch) and labels each face's image corners. OpenEXR's frame maps to ours as
// world (x, y, z) = exr (z, x, y); corner k is exr (+-1, +-1, +-1).
Vec3 corner(int k) {
  const double ex = (k & 1) ? 1 : -1, ey = (k & 2) ? 1 : -1, ez = (k & 4) ? 1 : -1;
  return v(ez, ex, ey);
}

TEST(CubeMap, OpenExrFacesMatchImfEnvmapsDiagrams) {
  const int n = 8, m = n - 1;
  // Face order +X, -X, +Y, -Y, +Z, -Z top to bottom; corners (top-left, top-right, bottom-left,
  // bottom-right) as the header's diagrams label them. Pixel centres lie on the cube's edges.
  const int labels[6][4] = {{3, 7, 1, 5}, {6, 2, 4, 0}, {6, 7, 2, 3},
                            {0, 1, 4, 5}, {7, 6, 5, 4}, {2, 3, 0, 1}};
  for (int f = 0; f < 6; ++f) {
    SCOPED_TRACE(f);
    expectDirection(PanoramaLayout::kExrCube, n, 0, f * n, corner(labels[f][0]));
    expectDirection(PanoramaLayout::kExrCube, n, m, f * n, corner(labels[f][1]));
    expectDirection(PanoramaLayout::kExrCube, n, 0, f * n + m, corner(labels[f][2]));
    expectDirection(PanoramaLayout::kExrCube, n, m, f * n + m, corner(labels[f][3]));
  }
  // Face centres (odd n: a pixel at the centre): +Z is forward (yaw 0, our equirect's centre
  // column, as OpenEXR's latitude-longitude map has +z at its centre), +X is yaw -90 (a quarter
  // turn left, where OpenEXR's longitude +pi/2 lies), +Y the zenith.
  const int o = 9, c = 4;
  expectDirection(PanoramaLayout::kExrCube, o, c, 4 * o + c, Vec3::UnitX());
  expectDirection(PanoramaLayout::kExrCube, o, c, 5 * o + c, -Vec3::UnitX());
  expectDirection(PanoramaLayout::kExrCube, o, c, 0 * o + c, directionFromYawPitch(-M_PI / 2, 0),
                  1e-12);
  expectDirection(PanoramaLayout::kExrCube, o, c, 1 * o + c, -Vec3::UnitY());
  expectDirection(PanoramaLayout::kExrCube, o, c, 2 * o + c, Vec3::UnitZ());
  expectDirection(PanoramaLayout::kExrCube, o, c, 3 * o + c, -Vec3::UnitZ());
  EXPECT_FALSE(cubeLayoutDirection(PanoramaLayout::kExrCube, n, n, 0));
  EXPECT_FALSE(cubeLayoutDirection(PanoramaLayout::kExrCube, n, 0, 6 * n));
}

TEST(CubeMap, HorizontalCrossIsTheUnfoldedCubeSeenFromInside) {
  const int n = 9, c = 4;
  auto cell = [&](int col, int row, const Vec3& want) {
    expectDirection(PanoramaLayout::kHorizontalCross, n, col * n + c, row * n + c, want);
  };
  cell(1, 1, directionFromYawPitch(0, 0));
  cell(0, 1, directionFromYawPitch(-M_PI / 2, 0));
  cell(2, 1, directionFromYawPitch(M_PI / 2, 0));
  cell(3, 1, directionFromYawPitch(M_PI, 0));
  cell(1, 0, Vec3::UnitZ());
  cell(1, 2, -Vec3::UnitZ());
  for (auto [col, row] : {std::pair{0, 0}, {2, 0}, {3, 0}, {0, 2}, {2, 2}, {3, 2}}) {
    EXPECT_FALSE(cubeLayoutDirection(PanoramaLayout::kHorizontalCross, n, col * n, row * n));
  }
  // Seen from inside: on the front face, the image's right is the viewer's right (yaw grows)
  // and the image's up is up.
  const Vec3 l = *cubeLayoutDirection(PanoramaLayout::kHorizontalCross, n, n + c - 1, n + c);
  const Vec3 r = *cubeLayoutDirection(PanoramaLayout::kHorizontalCross, n, n + c + 1, n + c);
  const Vec3 u = *cubeLayoutDirection(PanoramaLayout::kHorizontalCross, n, n + c, n + c - 1);
  EXPECT_LT(yawPitchFromDirection(l).yaw, 0.0);
  EXPECT_GT(yawPitchFromDirection(r).yaw, 0.0);
  EXPECT_GT(yawPitchFromDirection(u).pitch, 0.0);
  // Neighbouring pixels across each of the cube's 12 edges (5 joined in the image, 7 wrapping
  // round) are about one pixel's angle apart.
  const double pixel = M_PI / 2 / n;
  auto near = [&](int x0, int y0, int x1, int y1) {
    const Vec3 a = *cubeLayoutDirection(PanoramaLayout::kHorizontalCross, n, x0, y0);
    const Vec3 b = *cubeLayoutDirection(PanoramaLayout::kHorizontalCross, n, x1, y1);
    EXPECT_LT(angleBetween(a, b), 1.2 * pixel) << x0 << "," << y0 << " / " << x1 << "," << y1;
  };
  for (int k = 0; k < n; ++k) {
    near(n - 1, n + k, n, n + k);                      // left | front
    near(2 * n - 1, n + k, 2 * n, n + k);              // front | right
    near(3 * n - 1, n + k, 3 * n, n + k);              // right | back
    near(4 * n - 1, n + k, 0, n + k);                  // back | left (wrapping round)
    near(n + k, n - 1, n + k, n);                      // zenith / front
    near(n + k, 2 * n - 1, n + k, 2 * n);              // front / nadir
    near(n, k, k, n);                                  // zenith's left edge / left's top edge
    near(2 * n - 1, k, 3 * n - 1 - k, n);              // zenith's right edge / right's top edge
    near(n + k, 0, 4 * n - 1 - k, n);                  // zenith's top edge / back's top edge
    near(n, 2 * n + k, n - 1 - k, 2 * n - 1);          // nadir's left edge / left's bottom
    near(2 * n - 1, 2 * n + k, 2 * n + k, 2 * n - 1);  // nadir's right edge / right's bottom
    near(n + k, 3 * n - 1, 4 * n - 1 - k, 2 * n - 1);  // nadir's bottom edge / back's bottom
  }
}

/// A smooth scene: colour varies slowly with direction (no edges, so bilinear interpolation's
/// error is second order in the pixel size).
Rgba smooth(const Vec3& d) {
  return {float(0.5 + 0.4 * d.x()), float(0.5 + 0.4 * d.y() * d.z()),
          float(0.5 + 0.3 * std::sin(3 * d.z()) * d.x()), 1.0f};
}

struct Errors {
  double all = 0, inside = 0;
  double faces = 0;  ///< the renderer's faces alone (sampleCube, seamless), everywhere
};

TEST(CubeMap, WritersAndSamplersAreInverses) {
  for (PanoramaLayout layout : {PanoramaLayout::kExrCube, PanoramaLayout::kHorizontalCross}) {
    SCOPED_TRACE(panoramaLayoutName(layout));
    // Largest error against the scene over random directions: the file's own sampler and the
    // renderer's faces made from it, at face sizes n and 2n.
    auto errors = [&](int n) {
      const Image img = cubeLayoutFromFunction(layout, n, smooth);
      // At every pixel centre the sampler returns that pixel exactly.
      double worst = 0;
      for (int y = 0; y < img.height; ++y) {
        for (int x = 0; x < img.width; ++x) {
          const auto d = cubeLayoutDirection(layout, n, x, y);
          if (!d) continue;
          const Rgba s = sampleCubeLayout(img, layout, *d);
          worst = std::max(worst, double((s - Eigen::Map<const Rgba>(img.px(x, y))).norm()));
        }
      }
      EXPECT_LT(worst, 1e-5) << n;
      const CubeFaces faces = cubeFromLayout(img, layout, n);
      std::mt19937 rng(7);
      std::normal_distribution<double> g;
      // Inside: more than a texel of the coarser size (1/12 in face coordinates) from a face
      // edge, where the file layouts' samplers clamp (first order within half a texel of it);
      // the renderer's faces are sampled across edges (sampleCube, as the GL backend's
      // GL_TEXTURE_CUBE_MAP_SEAMLESS).
      Errors e;
      for (int k = 0; k < 20000; ++k) {
        const Vec3 d = Vec3(g(rng), g(rng), g(rng)).normalized();
        const Vec3 a = d.cwiseAbs();
        const double major = a.maxCoeff(), minor = (a.sum() - major - a.minCoeff()) / major;
        const bool inside = minor < 1.0 - 1.0 / 12.0;
        const double es = (sampleCubeLayout(img, layout, d) - smooth(d)).norm();
        const double ef = (sampleCube(faces, d) - smooth(d)).norm();
        e.all = std::max({e.all, es, ef});
        e.faces = std::max(e.faces, ef);
        if (inside) e.inside = std::max({e.inside, es, ef});
      }
      return e;
    };
    const Errors e24 = errors(24), e48 = errors(48);
    std::printf("%s: error %.2e at 24, %.2e at 48 (inside: %.2e, %.2e; faces: %.2e, %.2e)\n",
                panoramaLayoutName(layout), e24.all, e48.all, e24.inside, e48.inside, e24.faces,
                e48.faces);
    // Bilinear interpolation of a smooth scene: second order inside the faces, first order at
    // the edges (a misplaced or mirrored face would leave an error of the scene's own size,
    // about 0.5, at every size).
    EXPECT_LT(e48.all, 1e-2);
    EXPECT_LT(e48.all, 0.7 * e24.all);
    EXPECT_GT(e24.inside / e48.inside, 3.0);
    // The renderer's faces are sampled seamlessly: second order up to the edges (not within
    // half a texel of a corner, which 20000 random directions rarely reach: docs/renderer.md).
    EXPECT_GT(e24.faces / e48.faces, 3.0);
  }
}

TEST(CubeMap, SeamlessSamplingIsSecondOrderAtTheCorners) {
  // Directions within a texel of each of the cube's 8 corners, where a bilinear 2x2 reaches
  // beyond two edges at once: the largest error must fall as the square of the texel size (a
  // corner tap clamped on its neighbour's edge gave 2.0e-3, 9.2e-4, 4.4e-4 at 24, 48, 96).
  auto cornerError = [](int n) {
    const CubeFaces faces = cubeFromFunction(n, smooth);
    double worst = 0;
    for (int c = 0; c < 8; ++c) {
      const Vec3 corner((c & 1) ? 1 : -1, (c & 2) ? 1 : -1, (c & 4) ? 1 : -1);
      for (int a = -6; a <= 6; ++a) {
        for (int b = -6; b <= 6; ++b) {
          // Offsets up to a texel (2/n in face coordinates) along two directions across it.
          const Vec3 d = (corner + Vec3(a, b, -a - b) * (2.0 / n / 6.0)).normalized();
          worst = std::max(worst, double((sampleCube(faces, d) - smooth(d)).norm()));
        }
      }
    }
    return worst;
  };
  const double e24 = cornerError(24), e48 = cornerError(48), e96 = cornerError(96);
  std::printf("corners: error %.2e at 24, %.2e at 48, %.2e at 96\n", e24, e48, e96);
  EXPECT_GT(e24 / e48, 3.0);
  EXPECT_GT(e48 / e96, 3.0);
  EXPECT_LT(e48, 5e-4);
}

TEST(CubeMap, CrossFacesAreTheRenderersTexelsExactly) {
  // The cross's pixel centres are the renderer's texel centres: converting moves no sample.
  const int n = 16;
  const Image img = cubeLayoutFromFunction(PanoramaLayout::kHorizontalCross, n, smooth);
  const CubeFaces faces = cubeFromLayout(img, PanoramaLayout::kHorizontalCross, n);
  double worst = 0;
  for (int f = 0; f < 6; ++f) {
    for (int j = 0; j < n; ++j) {
      for (int i = 0; i < n; ++i) {
        const Rgba want = smooth(cubeFaceDirection(f, (i + 0.5) / n, (j + 0.5) / n));
        worst = std::max(worst, double((Eigen::Map<const Rgba>(faces[f].px(i, j)) - want).norm()));
      }
    }
  }
  EXPECT_LT(worst, 1e-5);
}

class CubeMapFiles : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = testing_support::testTempDir("relcam-cube-map-test"); }
  void TearDown() override {
    if (!HasFailure()) std::filesystem::remove_all(dir_);
  }
  std::filesystem::path dir_;
};

TEST_F(CubeMapFiles, LoadedByShapeAndRefusedWithTheirName) {
  const auto strip = dir_ / "strip.exr", cross = dir_ / "cross.exr", bad = dir_ / "bad.exr";
  ASSERT_TRUE(
      writeExr(strip, cubeLayoutFromFunction(PanoramaLayout::kExrCube, 32, smooth), {}, false));
  ASSERT_TRUE(writeExr(cross, cubeLayoutFromFunction(PanoramaLayout::kHorizontalCross, 32, smooth),
                       {}, false));
  ASSERT_TRUE(writeExr(bad, Image(300, 200)));
  std::mt19937 rng(3);
  std::normal_distribution<double> g;
  for (const auto& [path, layout] :
       {std::pair{strip, PanoramaLayout::kExrCube}, {cross, PanoramaLayout::kHorizontalCross}}) {
    auto p = loadPanoramaSource(path.string());
    ASSERT_TRUE(p) << p.error().describe();
    EXPECT_EQ(p->layout, layout);
    EXPECT_EQ(p->faceSize(), 32);
    ASSERT_TRUE(p->faces);
    EXPECT_TRUE(p->equirect.empty());
    double err = 0;
    for (int k = 0; k < 5000; ++k) {
      const Vec3 d = Vec3(g(rng), g(rng), g(rng)).normalized();
      err = std::max(err, double((p->sample(d) - smooth(d)).norm()));
    }
    EXPECT_LT(err, 1e-2) << path;
    // As a simulated camera's scene, too.
    auto env = panoramaEnvironment(path);
    ASSERT_TRUE(env);
    EXPECT_LT(((*env)(Vec3::UnitX()) - smooth(Vec3::UnitX()).head<3>()).norm(), 1e-2);
  }
  // A degenerate direction gets a finite colour (no undefined conversion of a NaN).
  const Image img = cubeLayoutFromFunction(PanoramaLayout::kHorizontalCross, 4, smooth);
  for (const Vec3& d : {Vec3::Zero().eval(), Vec3(std::nan(""), 0, 1)}) {
    EXPECT_TRUE(sampleCubeLayout(img, PanoramaLayout::kHorizontalCross, d).allFinite());
  }
  auto b = loadPanoramaSource(bad.string());
  ASSERT_FALSE(b);
  EXPECT_NE(b.error().message.find("bad.exr: 300x200 is not a panorama layout"), std::string::npos)
      << b.error().message;
}

TEST_F(CubeMapFiles, RendersTheSameFrameAsTheEquirectangularFile) {
  // One scene three ways (equirectangular 1024 x 512, an OpenEXR cube map and a cross of 256
  // texels a side, the renderer's own face size for that equirect), rendered through the same
  // Schwarzschild lens with the GL backend.
  const GridSpec wide{15.0, 1.5, true};
  auto scene = [&](const Vec3& d) { return gridColour(d, wide); };
  Image eq(1024, 512);
  for (int y = 0; y < eq.height; ++y) {
    for (int x = 0; x < eq.width; ++x) {
      const Rgba c = scene(directionFromEquirect((x + 0.5) / eq.width, (y + 0.5) / eq.height));
      std::copy(c.data(), c.data() + 4, eq.px(x, y));
    }
  }
  ASSERT_TRUE(writeExr(dir_ / "eq.exr", eq, {}, false));
  ASSERT_TRUE(writeExr(dir_ / "strip.exr",
                       cubeLayoutFromFunction(PanoramaLayout::kExrCube, 256, scene), {}, false));
  ASSERT_TRUE(writeExr(dir_ / "cross.exr",
                       cubeLayoutFromFunction(PanoramaLayout::kHorizontalCross, 256, scene), {},
                       false));
  FrameRenderer::Frame f;
  f.view.metric = MetricParams::schwarzschild(6.0);
  f.settings.camera.width = 320;
  f.settings.camera.height = 180;
  f.settings.camera.fov_deg = 100.0;
  f.settings.camera.yaw = degToRad(150.0);
  f.settings.filter.filter = Filter::kTrilinear;
  auto render = [&](const std::string& name) -> Image {
    auto p = loadPanoramaSource((dir_ / name).string());
    EXPECT_TRUE(p) << p.error().describe();
    if (!p) return {};
    auto r = FrameRenderer::create(std::move(*p), {});
    EXPECT_TRUE(r) << r.error().describe();
    if (!r) return {};
    auto img = (*r)->render(f);
    EXPECT_TRUE(img) << img.error().describe();
    return img ? std::move(*img) : Image();
  };
  const Image a = render("eq.exr"), b = render("strip.exr"), c = render("cross.exr");
  ASSERT_FALSE(a.empty() || b.empty() || c.empty());
  const Quality qb = compareImages(b, a), qc = compareImages(c, a), qbc = compareImages(b, c);
  std::printf(
      "cube map vs equirect: OpenEXR %.1f dB (SSIM %.4f), cross %.1f dB (SSIM %.4f), "
      "OpenEXR vs cross %.1f dB\n",
      qb.psnr_db, qb.ssim, qc.psnr_db, qc.ssim, qbc.psnr_db);
  // Measured 62.7 and 59.1 dB: the three differ only in how the texels were resampled.
  EXPECT_GT(qb.psnr_db, 50.0);
  EXPECT_GT(qc.psnr_db, 50.0);
  EXPECT_GT(qb.ssim, 0.999);
  EXPECT_GT(qc.ssim, 0.999);
  // A mirrored or rotated face would leave a face's worth of wrong pixels: the frame looks into
  // the hole with the sky wrapped round it, so every face reaches it.
  EXPECT_GT(qbc.psnr_db, 50.0);
}

}  // namespace
}  // namespace relcam::render
