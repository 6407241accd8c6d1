// The visible-region planner (render/visibility.h): the mask against a dense per-pixel
// evaluation of the frames, planned shot counts for the named views, the fallback to the full
// sphere, and the recommended panorama resolution against renders at half and twice of it.
#include "relcam/render/visibility.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>

#include "relcam/render/cpu_renderer.h"
#include "relcam/render/keyframes.h"
#include "relcam/rig/capture_plan.h"
#include "view_frame.h"

namespace relcam::render {
namespace {

using physics::MetricKind;
using physics::MetricParams;

using test::view;

MetricParams warp(double v) {
  MetricParams p;
  p.kind = MetricKind::kAlcubierre;
  p.v = v;
  return p;
}
MetricParams schwarzschild(double r) {
  MetricParams p;
  p.kind = MetricKind::kSchwarzschild;
  p.r_obs = r;
  return p;
}
MetricParams minkowski(double beta) {
  MetricParams p;
  p.kind = MetricKind::kMinkowski;
  p.beta = beta;
  return p;
}

/// Source directions of n x n jittered samples per pixel, through the renderer's map and the
/// exact map (the CPU reference's): how many escaped, and how many of those the mask misses.
struct Dense {
  std::size_t escaped = 0, missed = 0;
};
Dense denseMisses(const FrameRenderer::Frame& f, const SphereMask& mask, int n) {
  Dense d;
  auto gpu = FrameMap::make(f);
  EXPECT_TRUE(gpu) << gpu.error().message;
  const OutputCamera& cam = f.settings.camera;
  auto ref = makeReferenceMap(f.view.metric, f.method, cameraBudgetRad(cam, f.budget_px));
  EXPECT_TRUE(ref) << ref.error().message;
  const ExactView exact(f.view, *ref);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int y = 0; y < cam.height; ++y) {
    for (int x = 0; x < cam.width; ++x) {
      for (int k = 0; k < n * n; ++k) {
        const double sx = x + (k % n + u(rng)) / n, sy = y + (k / n + u(rng)) / n;
        for (const SourceSample& s :
             {gpu->at(sx, sy), exact(cam.toWorld() * *cam.cameraDirection(sx, sy))}) {
          if (!s.escaped()) continue;
          ++d.escaped;
          d.missed += mask.test(s.direction) ? 0 : 1;
        }
      }
    }
  }
  return d;
}

/// Shots of a mask plan and of the full sphere for a 60 x 45 deg lens, 25% overlap.
std::pair<std::size_t, std::size_t> shots(const SphereMask& mask) {
  rig::PlanRequest rq;
  rq.hfov_deg = 60;
  rq.vfov_deg = 45;
  rq.overlap = 0.25;
  auto full = rig::CapturePlan::make(rq);
  rq.mask = mask;
  auto planned = rig::CapturePlan::make(rq);
  EXPECT_TRUE(full && planned);
  EXPECT_EQ(planned->fullSphereShotCount(), full->shots().size());
  return {planned->shots().size(), full->shots().size()};
}

TEST(Visibility, MaskHoldsEverySourceADensePerPixelEvaluationSamples) {
  // partial: the mask must leave most of the sphere out (the side view sees the shadow's edge,
  // where rays wind around the hole; the warp's back view spans the blind cone's steep rim).
  struct Case {
    const char* name;
    FrameRenderer::Frame f;
    bool partial;
  } cases[] = {{"warp v=5 front", view(warp(5), 0), true},
               {"warp v=1.2 back", view(warp(1.2), 180), false},
               {"schwarzschild r=6 away", view(schwarzschild(6), 0), true},
               {"schwarzschild r=6 side", view(schwarzschild(6), 100), false},
               {"sr beta=0.9 back, boosted", view(minkowski(0.9), 150), true}};
  cases[4].f.view.boost = Boost{0.3, directionFromYawPitch(0.5, 0.2)};
  for (auto& c : cases) {
    VisibilityOptions o;
    o.calibration_margin_deg = 0.0;  // the mask alone must hold the samples
    auto v = computeVisibility({c.f}, o);
    ASSERT_TRUE(v) << v.error().message;
    const Dense d = denseMisses(c.f, v->mask, 4);
    EXPECT_GT(d.escaped, 0u) << c.name;
    EXPECT_EQ(d.missed, 0u) << c.name << ": coverage " << v->coverage;
    if (c.partial) {
      EXPECT_LT(v->coverage, 0.5) << c.name;
    }
    std::printf(
        "%-28s coverage %.3f, %zu samples, magnification %.1f px/rad (largest %.1f) -> width "
        "%d, %.0f ms\n",
        c.name, v->coverage, v->samples, v->sizing_magnification, v->max_magnification,
        v->recommended_width, v->ms);
  }
}

TEST(Visibility, NamedViewsNeedFewerShotsAndAWrappingViewTheFullSphere) {
  // Default margins (0.5 deg calibration), the resolution of `relcam render`'s default frame.
  auto front = computeVisibility({view(warp(5), 0, 320, 180)});
  auto away = computeVisibility({view(schwarzschild(6), 0, 320, 180)});
  auto hole = computeVisibility({view(schwarzschild(6), 180, 320, 180, 120)});
  ASSERT_TRUE(front && away && hole);
  const auto [nf, full] = shots(front->mask);
  const auto [na, full2] = shots(away->mask);
  const auto [nh, full3] = shots(hole->mask);
  std::printf(
      "shots: warp v=5 front %zu, schwarzschild r=6 away %zu, looking at the hole %zu, "
      "full sphere %zu\n",
      nf, na, nh, full);
  std::printf("coverage: %.3f %.3f %.3f\n", front->coverage, away->coverage, hole->coverage);
  EXPECT_LT(nf, full);
  EXPECT_LT(na, full);
  EXPECT_FALSE(front->full_sphere);
  EXPECT_FALSE(away->full_sphere);
  // Rays that graze the photon sphere wind around the hole: every direction is seen.
  EXPECT_TRUE(hole->full_sphere);
  EXPECT_EQ(nh, full3);
  EXPECT_NEAR(hole->coverage, 1.0, 1e-9);
}

TEST(Visibility, SequencesUniteTheirFrames) {
  FrameRenderer::Frame base = view(warp(5), 0, 96, 54);
  auto keys = parseKeyframes("yaw=0@0,yaw=120@1");
  ASSERT_TRUE(keys);
  auto frames = sequenceFrames(base, &*keys, 5);
  ASSERT_TRUE(frames);
  ASSERT_EQ(frames->size(), 5u);
  EXPECT_NEAR(frames->back().settings.camera.yaw, degToRad(120), 1e-12);
  auto all = computeVisibility(*frames);
  auto first = computeVisibility({frames->front()});
  ASSERT_TRUE(all && first);
  EXPECT_EQ(all->frames, 5u);
  EXPECT_GT(all->coverage, first->coverage);
  // The union contains the first frame's mask.
  SphereMask u = all->mask;
  ASSERT_TRUE(u.unite(first->mask));
  EXPECT_TRUE(u == all->mask);
  for (const auto& f : *frames) EXPECT_EQ(denseMisses(f, all->mask, 2).missed, 0u);
  EXPECT_FALSE(sequenceFrames(base, &*keys, 0));  // keys without a frame count
}

TEST(Visibility, RecommendedResolutionIsWhereThePanoramaStopsLimiting) {
  // Special relativity at beta = 0.5 looking back: the rear sky is magnified by about 1.7.
  FrameRenderer::Frame f = view(minkowski(0.5), 180, 96, 54);
  auto v = computeVisibility({f});
  ASSERT_TRUE(v);
  const int w = v->recommended_width;
  ASSERT_FALSE(v->width_clamped);
  const double flat_px_per_rad = f.settings.camera.focalPx();
  EXPECT_GT(v->sizing_magnification, 1.5 * flat_px_per_rad);  // magnified: above the flat need
  // The width follows the magnification of all but 5% of the frame: 2 pi k m, k texels per
  // footprint; the largest (at the corners) is a little more.
  EXPECT_NEAR(w, 2 * std::numbers::pi * 1.5 * v->sizing_magnification, 64);
  EXPECT_GT(v->max_magnification, v->sizing_magnification);
  EXPECT_LT(v->max_magnification, 1.2 * v->sizing_magnification);
  GridSpec g;
  g.spacing_deg = 3.0;
  g.line_sigma_deg = 0.2;
  const Image twice = makeGridPanorama(2 * w, g, 2);  // band-limited enough for the halvings
  const Image at = halve(twice), half = halve(at);
  auto ref_map = makeReferenceMap(f.view.metric, f.method, 1e-6);
  ASSERT_TRUE(ref_map);
  const ExactView exact(f.view, *ref_map);
  // The ground truth: 8 x 8 samples per pixel of the exact content. The renders: 2 x 2 samples
  // per pixel (the ss2 filter; bilinear and footprint take fewer), each bilinear in the panorama.
  ReferenceSettings truth_rs, rs;
  truth_rs.samples_per_axis = 8;
  truth_rs.seed = 99;
  rs.samples_per_axis = 2;
  const Image truth = renderReference(
      f.settings.camera, exact, [&](const Vec3& d) { return gridColour(d, g); }, truth_rs);
  auto psnr = [&](const Image& pano) {
    const Image img = renderReference(
        f.settings.camera, exact, [&](const Vec3& d) { return sampleEquirect(pano, d); }, rs);
    return compareImages(img, truth).psnr_db;
  };
  const double p2 = psnr(twice), p1 = psnr(at), ph = psnr(half);
  std::printf(
      "width %d (magnification %.1f px/rad, largest %.1f): PSNR at 2W %.2f dB, W %.2f, W/2 %.2f\n",
      w, v->sizing_magnification, v->max_magnification, p2, p1, ph);
  EXPECT_LE(p2 - p1, 0.5);
  EXPECT_GT(p2 - ph, 2.0 * std::max(0.25, p2 - p1));
}

TEST(Visibility, ACausticDoesNotAskForTheClampedWidth) {
  // Looking back at v = 1.2 the map folds at the blind cone's rim: the magnification there is
  // unbounded over a vanishing area. Sizing the panorama for it asked for the 32768 clamp
  // (537 Mpx) where a render from 18432 and from 9216 differed by 0.01 dB (bench/SCENE.md).
  auto v = computeVisibility({view(warp(1.2), 180)});
  ASSERT_TRUE(v);
  EXPECT_GT(v->max_magnification, 1e5);
  EXPECT_FALSE(v->width_clamped);
  EXPECT_LT(v->recommended_width, 8192);
  EXPECT_NEAR(v->recommended_width, 2 * std::numbers::pi * 1.5 * v->sizing_magnification, 64);
  // The percentile is an option: 1 sizes for the largest again.
  VisibilityOptions o;
  o.magnification_percentile = 1.0;
  auto largest = computeVisibility({view(warp(1.2), 180)}, o);
  ASSERT_TRUE(largest);
  EXPECT_TRUE(largest->width_clamped);
  o.magnification_percentile = 0.3;
  EXPECT_FALSE(computeVisibility({view(warp(1.2), 180)}, o));
}

TEST(Visibility, FiltersOfManySamplesGetTwiceTheWidth) {
  // 4 x 4 samples a pixel come close to the pixel's box, and a panorama at 1.5 texels a
  // footprint then lost up to 4.6 dB against twice the width (bench/SCENE.md): they get k = 3.
  FrameRenderer::Frame f = view(minkowski(0.5), 180, 96, 54);
  auto bilinear = computeVisibility({f});
  f.settings.filter = *parseFilter("ss4");
  auto ss4 = computeVisibility({f});
  f.settings.filter = *parseFilter("ss2");
  auto ss2 = computeVisibility({f});
  ASSERT_TRUE(bilinear && ss4 && ss2);
  EXPECT_EQ(bilinear->texels_per_footprint, 1.5);
  EXPECT_EQ(ss2->texels_per_footprint, 1.5);
  EXPECT_EQ(ss4->texels_per_footprint, 3.0);
  EXPECT_EQ(ss2->recommended_width, bilinear->recommended_width);
  EXPECT_NEAR(ss4->recommended_width, 2 * std::numbers::pi * 3.0 * ss4->sizing_magnification, 64);
  EXPECT_NEAR(ss4->recommended_width, 2 * bilinear->recommended_width, 64);
  // A sequence takes each frame's own k: an ss4 frame that sees less magnification than a
  // bilinear one is sized by whichever needs more.
  FrameRenderer::Frame front = view(minkowski(0.5), 0, 96, 54);  // demagnified ahead
  front.settings.filter = *parseFilter("ss4");
  FrameRenderer::Frame back = view(minkowski(0.5), 180, 96, 54);
  auto both = computeVisibility({front, back});
  auto front_only = computeVisibility({front});
  ASSERT_TRUE(both && front_only);
  EXPECT_EQ(both->texels_per_footprint, 3.0);
  EXPECT_EQ(both->recommended_width,
            std::max(front_only->recommended_width, bilinear->recommended_width));
  // An explicit k overrides the filters'.
  VisibilityOptions o;
  o.texels_per_footprint = 1.5;
  f.settings.filter = *parseFilter("ss4");
  auto forced = computeVisibility({f}, o);
  ASSERT_TRUE(forced);
  EXPECT_EQ(forced->recommended_width, bilinear->recommended_width);
}

}  // namespace
}  // namespace relcam::render
