// Image quality of the OpenGL filters against the CPU reference on a real panorama, and temporal
// stability over a speed ramp. Margins are the measured values less a safety gap
// (docs/renderer.md lists the measurements).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "relcam/render/pipeline.h"

#ifndef RELCAM_SOURCE_DIR
#error RELCAM_SOURCE_DIR must be defined
#endif

namespace relcam::render {
namespace {

using physics::MetricKind;
using physics::MetricParams;

const std::string kCity = std::string(RELCAM_SOURCE_DIR) + "/data/panoramas/city.exr";

struct Renderers {
  std::unique_ptr<FrameRenderer> gl, cpu;
};

Renderers& renderers() {
  static Renderers r = [] {
    Renderers out;
    auto p = loadPanoramaSource(kCity);
    EXPECT_TRUE(p.has_value()) << (p ? "" : p.error().describe());
    if (!p) return out;
    auto gl = FrameRenderer::create(*p, {});
    EXPECT_TRUE(gl.has_value()) << (gl ? "" : gl.error().describe());
    FrameRenderer::Options co;
    co.backend = Backend::kCpu;
    co.reference_samples = 6;
    auto cpu = FrameRenderer::create(*p, co);
    EXPECT_TRUE(cpu.has_value());
    if (gl) out.gl = std::move(*gl);
    if (cpu) out.cpu = std::move(*cpu);
    return out;
  }();
  return r;
}

FrameRenderer::Frame lensedFrame() {
  FrameRenderer::Frame f;
  f.view.metric.kind = MetricKind::kSchwarzschild;
  f.view.metric.r_obs = 3.0;
  auto& c = f.settings.camera;
  c.width = 256;
  c.height = 144;
  c.fov_deg = 90.0;
  c.yaw = degToRad(90.0);  // across the photon ring: theta_c = 90 deg at r = 3
  return f;
}

Quality quality(const Image& img, const Image& ref) {
  // The panorama is HDR: compare after the PNG's clamp, on [0, 1].
  return compareImages(img, ref, 1.0);
}

TEST(GlQuality, FiltersAgainstTheReference) {
  Renderers& r = renderers();
  ASSERT_TRUE(r.gl && r.cpu);
  FrameRenderer::Frame f = lensedFrame();
  auto ref = r.cpu->render(f);
  ASSERT_TRUE(ref.has_value());
  EXPECT_EQ(countNonFinite(*ref), 0u);
  struct Row {
    const char* name;
    double psnr, ssim;
  };
  std::vector<Row> rows;
  for (const char* name : {"nearest", "bilinear", "trilinear", "footprint", "ss4"}) {
    f.settings.filter = *parseFilter(name);
    auto img = r.gl->render(f);
    ASSERT_TRUE(img.has_value()) << name << ": " << img.error().describe();
    EXPECT_EQ(countNonFinite(*img), 0u) << name;
    const Quality q = quality(*img, *ref);
    rows.push_back({name, q.psnr_db, q.ssim});
    std::printf("%-10s PSNR %6.2f dB  SSIM %.4f\n", name, q.psnr_db, q.ssim);
  }
  auto psnr = [&](const char* n) {
    for (const Row& row : rows) {
      if (std::string(row.name) == n) return row.psnr;
    }
    return 0.0;
  };
  // Better filters are closer to the reference, and the footprint filter beats bilinear by the
  // benchmark's target margin on this strongly lensed view.
  EXPECT_GT(psnr("bilinear"), psnr("nearest"));
  EXPECT_GT(psnr("footprint"), psnr("bilinear") + 3.0);
  EXPECT_GT(psnr("ss4"), psnr("bilinear") + 3.0);
  // GL and CPU agree: the supersampled GL image is within the reference's own noise.
  EXPECT_GT(psnr("ss4"), 30.0);
}

/// High-frequency temporal energy: mean squared second difference in time (smooth motion
/// cancels to first order; aliasing pops do not).
double temporalEnergy(const std::vector<Image>& frames) {
  double sum = 0.0;
  std::size_t n = 0;
  for (std::size_t k = 1; k + 1 < frames.size(); ++k) {
    for (std::size_t i = 0; i < frames[k].rgba.size(); ++i) {
      if (i % 4 == 3) continue;
      auto v = [&](std::size_t j) { return std::min(frames[j].rgba[i], 1.0f); };
      const double d2 = double(v(k + 1)) - 2.0 * v(k) + v(k - 1);
      sum += d2 * d2;
      ++n;
    }
  }
  return n ? sum / double(n) : 0.0;
}

TEST(GlQuality, FlickerFallsWithBetterFilters) {
  Renderers& r = renderers();
  ASSERT_TRUE(r.gl);
  const int frames = 60;
  std::vector<std::pair<std::string, double>> energy;
  for (const char* name : {"nearest", "bilinear", "footprint", "ss4"}) {
    std::vector<Image> seq;
    for (int k = 0; k < frames; ++k) {
      FrameRenderer::Frame f;
      f.view.metric.kind = MetricKind::kAlcubierre;
      f.view.metric.v = 0.8 + (5.0 - 0.8) * k / (frames - 1.0);  // the speed ramp
      f.settings.camera.width = 160;
      f.settings.camera.height = 90;
      f.settings.camera.fov_deg = 60.0;
      f.settings.filter = *parseFilter(name);
      auto img = r.gl->render(f);
      ASSERT_TRUE(img.has_value()) << "frame " << k << ": " << img.error().message;
      ASSERT_EQ(countNonFinite(*img), 0u);
      seq.push_back(std::move(*img));
    }
    energy.emplace_back(name, temporalEnergy(seq));
    std::printf("%-10s temporal energy %.4g\n", name, energy.back().second);
  }
  EXPECT_LT(energy[1].second, energy[0].second);  // bilinear < nearest
  EXPECT_LT(energy[2].second, energy[1].second);  // footprint < bilinear
  EXPECT_LT(energy[3].second, energy[1].second);  // ss4 < bilinear
}

}  // namespace
}  // namespace relcam::render
