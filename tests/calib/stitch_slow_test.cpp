// Stitching at full size (labels `accuracy;slow`): the benchmark capture, a full-sphere
// plan of a 65 deg lens at 1280 x 720 (25 % overlap), rendered through the true lens and head
// with 0.02 deg pointing noise; prints the rotation error, coverage, PSNR and timings
// (docs/stitch.md) and asserts them with the margins documented there.
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <numeric>

#include "stitch_fixtures.h"

namespace relcam::calib {
namespace {

using namespace stitch_fixtures;

/// CPU time of the process (user + system, all threads), seconds.
double cpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

TEST(StitchSlow, FullSize1280x720) {
  CaptureSpec spec;
  spec.name = "full";
  spec.width = 1280;
  spec.height = 720;
  spec.hfov_deg = 65.0;
  spec.samples_per_axis = 1;
  const Capture c = writeCapture(spec);
  ASSERT_FALSE(c.truth.empty());
  StitchOptions o;
  o.width = 4096;
  if (const char* it = std::getenv("RELCAM_STITCH_ITERATIONS")) o.max_iterations = std::atoi(it);
  o.progress = [](const std::string& s) { std::fprintf(stderr, "  %s\n", s.c_str()); };
  const double cpu0 = cpuSeconds();
  auto r = stitchCapture(c.dir, c.calibration, o);
  const double cpu = cpuSeconds() - cpu0;
  ASSERT_TRUE(r) << r.error().describe();
  const auto err = rotationErrors(*r, c);
  const double m = std::accumulate(err.begin(), err.end(), 0.0) / static_cast<double>(err.size());
  const double mx = *std::max_element(err.begin(), err.end());
  const Psnr psnr = panoramaPsnr(r->panorama, false);
  std::fprintf(stderr,
               "full size %zu shots: rotation error mean %.5f deg, max %.5f deg; coverage %.4f "
               "%%; PSNR %.2f dB (caps %.2f, band %.2f); total %.2f s\n",
               err.size(), m, mx, 100 * r->coverage, psnr.all, psnr.caps, psnr.band,
               r->timings.total_s);
  const auto al = alignedErrors(*r, c);
  const double am = std::accumulate(al.begin(), al.end(), 0.0) / static_cast<double>(al.size());
  const auto& t = r->timings;
  std::fprintf(stderr,
               "common rotation %.5f deg (the gauge: mean pointing noise); with it removed mean "
               "%.5f deg, max %.5f deg; RMS %.3f px over %zu observations\n"
               "stitch CPU time %.2f s (both cores; the wall time below depends on the load)\n"
               "timings: total %.2f s (read %.2f, features %.2f, matching %.2f, adjust %.2f, "
               "photometry %.2f, blend %.2f)\n",
               commonRotation(*r, c).norm(), am, *std::max_element(al.begin(), al.end()), r->rms_px,
               r->observations, cpu, t.total_s, t.load_s, t.features_s, t.matching_s, t.adjust_s,
               t.photometric_s, t.blend_s);
  for (const auto& d : r->diagnostics) std::fprintf(stderr, "diagnostic: %s\n", d.c_str());
  EXPECT_GE(r->coverage, 0.99999);
  // Measured (docs/stitch.md): 48 shots, mean 0.0044 deg (0.0025 deg with the common
  // rotation, the gauge, removed), max 0.0061 deg, PSNR 40.0 dB. Before the 1/4 px SIFT bias
  // was corrected in every octave (sift_features.h; it was corrected in the first octave only):
  // 0.0145 deg. Asserted with a margin of 1.5x and 1 dB, so that a regression shows.
  EXPECT_LT(m, 0.0065);
  EXPECT_LT(mx, 0.009);
  EXPECT_LT(am, 0.004);
  EXPECT_GT(psnr.all, 39.0);
  std::error_code ec;
  fs::remove_all(c.dir, ec);
}

}  // namespace
}  // namespace relcam::calib
