// The GLFW preview in a real window under Xvfb: `relcam preview` renders a few frames and takes a
// screenshot of its back buffer; the screenshot must show the view (compared with the same frame
// rendered headless through OSMesa: the same shaders on the same llvmpipe).
#include "relcam/render/preview.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "relcam/common/process.h"
#include "relcam/render/pipeline.h"

#ifndef RELCAM_SOURCE_DIR
#error RELCAM_SOURCE_DIR must be defined
#endif

namespace relcam::render {
namespace {

/// Rows [y0, y1) of an image.
Image rows(const Image& img, int y0, int y1) {
  Image out(img.width, y1 - y0);
  std::copy(img.px(0, y0), img.px(0, y0) + std::size_t(img.width) * (y1 - y0) * 4,
            out.rgba.begin());
  return out;
}

/// `relcam preview` of the warp at v = 2 in a 320 x 180 window under Xvfb: its screenshot.
Expected<Image> previewScreenshot(const std::string& city, bool overlay) {
  const std::filesystem::path shot = std::filesystem::temp_directory_path() /
                                     ("relcam_preview_" + std::to_string(getpid()) + ".png");
  // Under AddressSanitizer the child reports what GLFW's dlclose'd X11/GLX drivers keep (112
  // bytes in two callocs with no relcam frame): leak checking stays on for this process and
  // every in-process test; the window's child process only checks errors.
  if (const char* asan = std::getenv("ASAN_OPTIONS")) {
    setenv("ASAN_OPTIONS", (std::string(asan) + ":detect_leaks=0").c_str(), 1);
  }
  std::vector<std::string> args = {"xvfb-run",
                                   "-a",
                                   "-s",
                                   "-screen 0 1024x768x24",
                                   std::string(RELCAM_BINARY_DIR) + "/relcam",
                                   "preview",
                                   "--panorama",
                                   city,
                                   "--metric",
                                   "alcubierre",
                                   "--v",
                                   "2",
                                   "--size",
                                   "320x180",
                                   "--look",
                                   "30,5",
                                   "--max-frames",
                                   "3",
                                   "--screenshot",
                                   shot.string(),
                                   "--quiet"};
  if (!overlay) args.push_back("--no-overlay");
  auto rc = runProgram(args);
  if (!rc) return fail(ErrorCode::kUnsupported, "xvfb-run is missing (Debian package xvfb)");
  if (*rc != 0) return fail(ErrorCode::kIo, fmt::format("relcam preview exited {}", *rc));
  auto img = loadImage(shot);
  std::filesystem::remove(shot);
  return img;
}

TEST(Preview, WindowUnderXvfbShowsTheView) {
  const std::string city = std::string(RELCAM_SOURCE_DIR) + "/data/panoramas/city.exr";
  auto img = previewScreenshot(city, /*overlay=*/false);
  ASSERT_TRUE(img.has_value()) << img.error().describe();
  ASSERT_EQ(img->width, 320);
  ASSERT_EQ(img->height, 180);
  // Content: not blank, not one colour.
  double sum = 0, sum2 = 0;
  for (std::size_t i = 0; i < img->rgba.size(); i += 4) {
    const double l = img->rgba[i + 1];
    sum += l;
    sum2 += l * l;
  }
  const double n = double(img->rgba.size() / 4);
  const double sd = std::sqrt(std::max(0.0, sum2 / n - (sum / n) * (sum / n)));
  EXPECT_GT(sum / n, 0.05);
  EXPECT_GT(sd, 0.05);
  // The same frame headless.
  auto pano = loadPanoramaSource(city);
  ASSERT_TRUE(pano.has_value());
  auto r = FrameRenderer::create(std::move(*pano), {});
  ASSERT_TRUE(r.has_value()) << r.error().describe();
  FrameRenderer::Frame f;
  f.view.metric.kind = physics::MetricKind::kAlcubierre;
  f.view.metric.v = 2.0;
  f.settings.camera.width = 320;
  f.settings.camera.height = 180;
  f.settings.camera.yaw = degToRad(30.0);
  f.settings.camera.pitch = degToRad(5.0);
  auto ref = (*r)->render(f);
  ASSERT_TRUE(ref.has_value());
  // The screenshot went through 8-bit sRGB: compare in that space.
  Image ref8 = *ref;
  for (std::size_t i = 0; i < ref8.rgba.size(); ++i) {
    if (i % 4 != 3) {
      ref8.rgba[i] = srgbToLinear(std::round(linearToSrgb(ref8.rgba[i]) * 255.0f) / 255.0f);
    }
  }
  const Quality q = compareImages(*img, ref8, 1.0);
  EXPECT_GT(q.psnr_db, 40.0);
  std::printf("preview screenshot vs OSMesa: PSNR %.1f dB, SSIM %.4f\n", q.psnr_db, q.ssim);

  // With the overlay (the default): the same view below the band; the band is black with
  // white text (the view and the frame time) and no longer the view.
  auto with = previewScreenshot(city, /*overlay=*/true);
  ASSERT_TRUE(with.has_value()) << with.error().describe();
  ASSERT_EQ(with->width, 320);
  ASSERT_EQ(with->height, 180);
  const int band = 2 * kPreviewOverlayLinePx + 6;
  const Quality below = compareImages(rows(*with, band, 180), rows(ref8, band, 180), 1.0);
  EXPECT_GT(below.psnr_db, 40.0);
  std::size_t black = 0, white = 0;
  for (int y = 0; y < band; ++y) {
    for (int x = 0; x < 320; ++x) {
      const float* p = with->px(x, y);
      const float lo = std::min({p[0], p[1], p[2]}), hi = std::max({p[0], p[1], p[2]});
      black += hi < 1e-3f ? 1 : 0;
      white += lo > 0.5f ? 1 : 0;
    }
  }
  const double area = double(band) * 320;
  EXPECT_GT(black / area, 0.6) << "no dark band";
  EXPECT_GT(white, 300u) << "no text in the band";
  EXPECT_LT(white / area, 0.3);
  const Quality top = compareImages(rows(*with, 0, band), rows(ref8, 0, band), 1.0);
  EXPECT_LT(top.psnr_db, 20.0) << "the band shows the view";
  // The first line (the view, which does not change) reads as the preview drew it: upright and
  // where it belongs. Its reference flipped top to bottom must not match (the measure can tell).
  FrameSettings settings;  // relcam preview's default filter, bilinear, no colour shift
  settings.filter.filter = Filter::kBilinear;
  const std::string view = previewOverlayView(f.view.metric, settings);
  EXPECT_NE(view.find("bilinear"), std::string::npos) << view;
  const Image want = previewOverlayBand({view, ""}, 320);
  ASSERT_EQ(want.height, band);
  const int line = kPreviewOverlayLinePx + 3;  // the first line's glyphs and descenders
  Image flipped = rows(want, 0, line);
  for (int y = 0; y < line; ++y) {
    std::copy_n(want.px(0, line - 1 - y), 320 * 4, flipped.px(0, y));
  }
  const Quality text = compareImages(rows(*with, 0, line), rows(want, 0, line), 1.0);
  const Quality upside_down = compareImages(rows(*with, 0, line), flipped, 1.0);
  EXPECT_GT(text.psnr_db, 30.0) << "the first line is not the view's text, upright";
  EXPECT_LT(upside_down.psnr_db, text.psnr_db - 10.0);
  std::printf(
      "overlay: %.0f%% black, %zu text pixels; below it PSNR %.1f dB; its first line "
      "against the band drawn directly %.1f dB (flipped %.1f dB)\n",
      100.0 * black / area, white, below.psnr_db, text.psnr_db, upside_down.psnr_db);
}

}  // namespace
}  // namespace relcam::render
