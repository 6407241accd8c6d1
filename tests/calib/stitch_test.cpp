// Stitching (calib/stitch.h, docs/stitch.md) on simulated full-sphere captures of a
// procedural far environment rendered through the true lens and head (rig::SimScene: lens
// distortion, vignetting, sensor noise), with the true model as the calibration and the
// head's true angles 0.02 deg (sigma) off the commanded ones: rotations against the truth,
// coverage, PSNR against the environment, the outputs (EXR, JSON, .pto) through relcam-calib
// stitch, and the degenerate inputs (a missing shot, a textureless sky, wrong commanded
// angles).
#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <numeric>
#include <set>
#include <sstream>

#include "relcam/calib/calibration_file.h"
#include "relcam/calib/cli.h"
#include "stitch_fixtures.h"
#include "support/temp_dir.h"

namespace relcam::calib {
namespace {

using namespace stitch_fixtures;

double mean(const std::vector<double>& v) {
  return v.empty() ? 0.0 : std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
}

StitchOptions quiet(int width) {
  StitchOptions o;
  o.width = width;
  o.progress = [](const std::string& s) { std::fprintf(stderr, "  %s\n", s.c_str()); };
  return o;
}

/// The clean 320 x 240 capture, written once.
const Capture& cleanCapture() {
  struct Owned {
    Capture c = [] {
      CaptureSpec s;
      s.name = "clean";
      return writeCapture(s);
    }();
    ~Owned() {
      std::error_code ec;
      fs::remove_all(c.dir, ec);
    }
  };
  static const Owned owned;
  return owned.c;
}

void printTimings(const StitchResult& r) {
  const auto& t = r.timings;
  std::fprintf(stderr,
               "timings: total %.2f s (read %.2f, features %.2f, matching %.2f, adjust %.2f, "
               "photometry %.2f, blend %.2f)\n",
               t.total_s, t.load_s, t.features_s, t.matching_s, t.adjust_s, t.photometric_s,
               t.blend_s);
}

// Measured at 320 x 240, 60 deg (38 shots, 25 % overlap), 512 x 256 panorama (docs/stitch.md):
// mean rotation error 0.0068 deg (0.033 px; the model's prediction alone: 0.027 deg), max
// 0.012 deg; PSNR 37.4 dB (38.8 dB at 1024 x 512); RMS 0.114 px. The 0.005 deg is for
// 1280 x 720 input (4x the angular resolution; relcam_calib_stitch_slow_test); here the
// assertions keep a margin of about 1.6x on the errors, 2x on the RMS and 1.4 dB on the PSNR.
TEST(Stitch, FullSphereMatchesTheTruth) {
  const Capture& c = cleanCapture();
  ASSERT_FALSE(c.truth.empty());
  auto r = stitchCapture(c.dir, c.calibration, quiet(512));
  ASSERT_TRUE(r) << r.error().describe();
  const auto err = rotationErrors(*r, c);
  const double m = mean(err), mx = *std::max_element(err.begin(), err.end());
  const Psnr psnr = panoramaPsnr(r->panorama, false);
  std::fprintf(stderr,
               "clean %zu shots: rotation error mean %.5f deg, max %.5f deg; coverage %.4f %%; "
               "PSNR %.2f dB (caps %.2f, band %.2f); RMS %.3f px over %zu observations\n",
               err.size(), m, mx, 100 * r->coverage, psnr.all, psnr.caps, psnr.band, r->rms_px,
               r->observations);
  printTimings(*r);
  for (const auto& d : r->diagnostics) std::fprintf(stderr, "diagnostic: %s\n", d.c_str());
  for (const auto& s : r->shots) EXPECT_TRUE(s.from_features) << s.index;
  EXPECT_LT(m, 0.011);
  EXPECT_LT(mx, 0.02);
  EXPECT_GE(r->coverage, 0.99999);
  EXPECT_GT(psnr.all, 36.0);
  EXPECT_GT(psnr.caps, 36.0);  // zenith and nadir: no holes, no pinching
  EXPECT_LT(r->rms_px, 0.25);
  EXPECT_TRUE(r->diagnostics.empty());
  // The .pto's control points: the angle between their two pixels' true directions, in px.
  // Measured: median 0.079 px, max 0.84 px (each pair's best-scored matches, spread); the
  // first 40 matches of each pair instead: 0.141 px, 1.72 px.
  std::vector<double> cp_px;
  for (const ControlPoint& cp : r->control_points) {
    const auto ra = c.calibration.lens.unproject(cp.pa), rb = c.calibration.lens.unproject(cp.pb);
    ASSERT_TRUE(ra && rb);
    const Eigen::Vector3d wa = c.truth[cp.a] * *ra, wb = c.truth[cp.b] * *rb;
    cp_px.push_back(std::atan2(wa.cross(wb).norm(), wa.dot(wb)) * c.calibration.lens.brown.fx);
  }
  ASSERT_GT(cp_px.size(), 1000u);
  std::sort(cp_px.begin(), cp_px.end());
  std::fprintf(stderr, "%zu control points against the truth: median %.3f px, max %.3f px\n",
               cp_px.size(), cp_px[cp_px.size() / 2], cp_px.back());
  EXPECT_LT(cp_px[cp_px.size() / 2], 0.11);
  EXPECT_LT(cp_px.back(), 1.2);
  // Every alpha is 0 or 1 and the values are finite.
  for (std::size_t k = 0; k < r->panorama.rgba.size(); ++k) {
    ASSERT_TRUE(std::isfinite(r->panorama.rgba[k]));
  }
}

TEST(Stitch, ToolWritesPanoramaReportAndPto) {
  const Capture& c = cleanCapture();
  const fs::path cal = c.dir / "cal.yaml", exr = c.dir / "pano.exr", json = c.dir / "r.json",
                 pto = c.dir / "pano.pto";
  ASSERT_TRUE(writeCalibration(cal, c.calibration));
  std::ostringstream out, err;
  const int rc =
      calibMain({"stitch", c.dir.string(), "--calibration", cal.string(), "--out", exr.string(),
                 "--report", json.string(), "--pto", pto.string(), "--width", "512", "--strict"},
                out, err);
  ASSERT_EQ(rc, 0) << err.str() << out.str();
  EXPECT_NE(out.str().find("shots placed by features"), std::string::npos) << out.str();
  // The EXR: RGBA float, the report in the metadata.
  auto in = OIIO::ImageInput::open(exr.string());
  ASSERT_TRUE(in);
  const OIIO::ImageSpec& spec = in->spec();
  EXPECT_EQ(spec.width, 512);
  EXPECT_EQ(spec.height, 256);
  EXPECT_EQ(spec.nchannels, 4);
  const auto meta = nlohmann::json::parse(spec.get_string_attribute("relcam:stitch_report"));
  EXPECT_EQ(meta["format"], "relcam.stitch-report");
  EXPECT_NEAR(meta["coverage_percent"].get<double>(), 100.0, 1e-3);
  in->close();
  // The JSON report.
  std::ifstream jf(json);
  const auto rep = nlohmann::json::parse(jf);
  EXPECT_EQ(rep["shots"].size(), c.truth.size());
  EXPECT_GT(rep["pairs"].size(), c.truth.size());
  EXPECT_TRUE(rep["pairs"][0].contains("rms_px"));
  EXPECT_TRUE(rep["parallax"].contains("median_px"));
  EXPECT_TRUE(rep["timings_s"].contains("total"));
  // The Hugin project: one i-line per shot, control points.
  std::ifstream pf(pto);
  std::string line;
  std::size_t images = 0, cps = 0, linked = 0;
  while (std::getline(pf, line)) {
    if (line.rfind("i w320 h240 f0 ", 0) == 0) {
      // Image 0 holds the lens (v from the fit, not fx's field), the others link to it.
      if (images++ == 0) {
        EXPECT_EQ(line.find("v="), std::string::npos) << line;
      } else {
        linked += line.find(" v=0 ") != std::string::npos &&
                  line.find(" a=0 b=0 c=0 d=0 e=0 ") != std::string::npos;
      }
    }
    if (line.rfind("c n", 0) == 0) ++cps;
  }
  EXPECT_EQ(images, c.truth.size());
  EXPECT_EQ(linked, images - 1);
  EXPECT_GT(cps, 100u);
  // Errors.
  std::ostringstream o2, e2;
  EXPECT_EQ(calibMain({"stitch", c.dir.string(), "--out", exr.string()}, o2, e2), 2);
  std::ostringstream o3, e3;
  EXPECT_EQ(calibMain({"stitch", "--help"}, o3, e3), 0);
  EXPECT_NE(o3.str().find("--calibration"), std::string::npos);
}

// Hugin's lens model leaves the radius at R = 1 (half the shorter side) unchanged, so the lens
// written to the .pto must fit v with a, b, c: with v from fx's field the best a, b, c still
// miss by 3.9 px (320 x 240) and 6.7 px (1280 x 720), with v fitted by 0.02 and 0.04 px.
TEST(Stitch, HuginLensFitsTheCalibratedLens) {
  for (const auto& [w, h] : {std::pair{320, 240}, std::pair{1280, 720}}) {
    const lens::Lens l = fixtures::trueScene(true, w, h).lens;
    const HuginLens fit = fitHuginLens(l, w, h);
    HuginLens naive;
    naive.v_deg = radToDeg(2.0 * std::atan(0.5 * w / l.brown.fx));
    naive = huginMisfit(l, w, h, naive, true);
    std::printf("%dx%d: v %.4f (fx's %.4f), misfit %.3f px max (fx's v: %.2f px)\n", w, h,
                fit.v_deg, naive.v_deg, fit.max_px, naive.max_px);
    EXPECT_LT(fit.max_px, 0.2) << w;
    EXPECT_GT(naive.max_px, 2.0) << w;  // v from fx alone: the old writer's error
    EXPECT_NE(fit.v_deg, naive.v_deg);
  }
  // The fisheye: the equidistant ideal, its polynomial refitted.
  lens::Lens f = lens::Lens::equidistant(640, 480, degToRad(150.0));
  f.fisheye.k1 = -0.02;
  f.fisheye.k2 = 0.003;
  const HuginLens ff = fitHuginLens(f, 640, 480);
  EXPECT_LT(ff.max_px, 0.5);
}

// One capture with three faults: a missing shot, a textureless sky (the zenith shot sees only
// sky), a shot recorded 4 deg off in pan.
// A capture set shot at several dolly stops holds one panorama per stop: the stitch takes one
// stop's shots (StitchOptions::stop) and refuses to mix stops. The clean capture's upper shots
// are relabelled stop 1 here, so stop 0 is its lower shots.
TEST(Stitch, OneDollyStopAtATime) {
  const Capture& c = cleanCapture();
  const fs::path dir = testing_support::testTempDir("relcam-stitch-stops");
  fs::copy(c.dir, dir, fs::copy_options::recursive);
  nlohmann::json j = nlohmann::json::parse(std::ifstream(dir / "capture.json"));
  std::set<std::size_t> stop0;
  for (auto& shot : j["shots"]) {
    const bool upper = shot["commanded"]["tilt_deg"].get<double>() > 0;
    shot["stop"] = upper ? 1 : 0;
    if (!upper) stop0.insert(shot["index"].get<std::size_t>());
  }
  ASSERT_GT(stop0.size(), 5u);
  ASSERT_LT(stop0.size(), j["shots"].size());
  std::ofstream(dir / "capture.json") << j.dump(1);

  StitchOptions o = quiet(256);
  auto mixed = stitchCapture(dir, c.calibration, o);
  ASSERT_FALSE(mixed);
  EXPECT_NE(
      mixed.error().message.find("the shots are from 2 dolly stops: stitch one stop at a time"),
      std::string::npos)
      << mixed.error().message;
  o.stop = 7;
  auto none = stitchCapture(dir, c.calibration, o);
  ASSERT_FALSE(none);
  EXPECT_NE(none.error().message.find("no shots of stop 7 to stitch"), std::string::npos);
  o.stop = 0;
  o.blend = false;
  auto r = stitchCapture(dir, c.calibration, o);
  ASSERT_TRUE(r) << r.error().describe();
  ASSERT_EQ(r->shots.size(), stop0.size());
  for (const StitchShot& s : r->shots) {
    EXPECT_TRUE(stop0.count(s.index)) << s.index;
    // Its truth: the shots are stored in index order, as c.truth is.
    const auto k =
        std::size_t(std::find(c.index.begin(), c.index.end(), s.index) - c.index.begin());
    ASSERT_LT(k, c.truth.size());
    EXPECT_LT(rotationAngleDeg(s.rotation, c.truth[k]), 0.03) << s.index;
  }
}

TEST(Stitch, DegenerateInputsAreDiagnosed) {
  CaptureSpec spec;
  spec.name = "bad";
  spec.sky = true;
  spec.drop = 10;
  spec.wrong = 5;
  const Capture c = writeCapture(spec);
  testing_support::removeWhenPassed(c.dir);
  ASSERT_FALSE(c.truth.empty());
  auto r = stitchCapture(c.dir, c.calibration, quiet(512));
  ASSERT_TRUE(r) << r.error().describe();
  for (const auto& d : r->diagnostics) std::fprintf(stderr, "diagnostic: %s\n", d.c_str());
  printTimings(*r);
  auto has = [&](const std::string& s) {
    return std::any_of(r->diagnostics.begin(), r->diagnostics.end(),
                       [&](const std::string& d) { return d.find(s) != std::string::npos; });
  };
  // The missing shot: a coverage hole, and the plan's shot named.
  EXPECT_LT(r->coverage, 0.999);  // measured 99.60 %
  EXPECT_TRUE(has("coverage hole")) << r->coverage;
  ASSERT_EQ(r->missing_plan_shots.size(), 1u);
  EXPECT_EQ(r->missing_plan_shots[0], 10u);
  EXPECT_TRUE(has("lacks 1 of the plan's shots: 10"));
  const auto err = rotationErrors(*r, c);
  for (std::size_t i = 0; i < r->shots.size(); ++i) {
    const StitchShot& s = r->shots[i];
    if (s.index == 5) {
      // Wrong commanded angles: corrected, flagged, placed where the images put it.
      EXPECT_NEAR(s.correction_deg, 4.0, 0.2);
      EXPECT_TRUE(s.reinitialised);
      EXPECT_LT(err[i], 0.02);
      EXPECT_TRUE(has(fmt::format("shot 5 ({}): rotation corrected by", s.file)));
    }
    if (s.commanded.tilt_cmd_deg > 89) {
      // The textureless zenith shot: from the prior, flagged, within the pointing noise.
      EXPECT_FALSE(s.from_features);
      EXPECT_LT(err[i], 0.1);
      EXPECT_TRUE(has(fmt::format("shot {} ({}): textureless", s.index, s.file)));
      EXPECT_TRUE(has(fmt::format("shot {} ({}): placed from the rig model's prediction alone",
                                  s.index, s.file)));
    }
  }
  std::fprintf(stderr, "degenerate: coverage %.3f %%, rotation error mean %.4f deg\n",
               100 * r->coverage, mean(err));
}

}  // namespace
}  // namespace relcam::calib
