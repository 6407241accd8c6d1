// Lens intrinsics from chessboard images (calib/intrinsics.h): boards rendered through known
// lenses (antialiased, with pixel noise) are detected to a small fraction of a pixel, the
// calibration recovers the lens (focal length within the 0.05 %), and the findings a
// user acts on are reported: too few views, views all facing the camera, a bad view, a blank
// image. The relcam-calib intrinsics and simulate-board commands run in-process.
#include "relcam/calib/intrinsics.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <numbers>
#include <numeric>
#include <random>
#include <sstream>

#include "calib_fixtures.h"
#include "relcam/calib/calibration_file.h"
#include "relcam/calib/cli.h"

namespace relcam::calib {
namespace {

namespace fs = std::filesystem;
constexpr int kW = 640;
constexpr int kH = 480;

lens::Lens truePinhole() { return exampleBoardLens(lens::Lens::Model::kBrownConrady, kW, kH); }
lens::Lens trueFisheye() { return exampleBoardLens(lens::Lens::Model::kFisheye, kW, kH); }

/// The detected corners against the true ones, in whichever of the two orders (OpenCV may
/// start from the opposite corner) fits: each corner's error in pixels.
std::vector<double> detectionErrors(const std::vector<Eigen::Vector2d>& found,
                                    const std::vector<std::optional<Eigen::Vector2d>>& truth) {
  std::vector<double> fwd, rev;
  const std::size_t n = truth.size();
  for (std::size_t k = 0; k < n; ++k) {
    fwd.push_back((found[k] - *truth[k]).norm());
    rev.push_back((found[k] - *truth[n - 1 - k]).norm());
  }
  return std::accumulate(fwd.begin(), fwd.end(), 0.0) < std::accumulate(rev.begin(), rev.end(), 0.0)
             ? fwd
             : rev;
}

std::vector<BoardView> renderViews(const lens::Lens& l, const BoardSpec& b,
                                   const std::vector<BoardPose>& poses, int* found = nullptr) {
  std::vector<BoardView> views;
  for (std::size_t i = 0; i < poses.size(); ++i) {
    const GrayImage img = renderBoard(l, kW, kH, b, poses[i], 1.0, 10 + i);
    auto c = detectChessboard(img, b);
    if (c) views.push_back({"view-" + std::to_string(i), std::move(*c)});
  }
  if (found) *found = static_cast<int>(views.size());
  return views;
}

TEST(Intrinsics, CornersAreFoundToAFewHundredthsOfAPixel) {
  const BoardSpec b;
  for (const lens::Lens& l : {truePinhole(), trueFisheye()}) {
    const auto poses = boardPoses(l, kW, kH, b, 9);
    int found = 0;
    double worst = 0, sum2 = 0;
    std::size_t n = 0;
    for (std::size_t i = 0; i < poses.size(); ++i) {
      const auto truth = projectBoard(l, b, poses[i]);
      for (const auto& t : truth) ASSERT_TRUE(t);
      const GrayImage img = renderBoard(l, kW, kH, b, poses[i], 1.0, 3 + i);
      const auto c = detectChessboard(img, b);
      if (!c) continue;
      ++found;
      for (double e : detectionErrors(*c, truth)) {
        worst = std::max(worst, e);
        sum2 += e * e;
        ++n;
      }
    }
    const double rms = std::sqrt(sum2 / static_cast<double>(std::max<std::size_t>(n, 1)));
    std::printf("model %d: %d of 9 boards found, corner error RMS %.3f px, max %.3f px\n",
                static_cast<int>(l.model), found, rms, worst);
    EXPECT_EQ(found, 9) << "model " << static_cast<int>(l.model);
    EXPECT_LT(rms, 0.06) << "model " << static_cast<int>(l.model);
    EXPECT_LT(worst, 0.25) << "model " << static_cast<int>(l.model);
  }
}

TEST(Intrinsics, NoBoardInABlankOrClippedImage) {
  const BoardSpec b;
  GrayImage blank{kW, kH, std::vector<std::uint8_t>(kW * kH, 128)};
  EXPECT_FALSE(detectChessboard(blank, b));
  // The board pushed half out of the frame.
  const lens::Lens l = truePinhole();
  BoardPose p = boardPoses(l, kW, kH, b, 1)[0];
  p.t_mm.y() += 250;
  EXPECT_FALSE(detectChessboard(renderBoard(l, kW, kH, b, p), b));
  // A wrongly sized buffer is refused, not read past its end.
  GrayImage bad{kW, kH, std::vector<std::uint8_t>(10, 0)};
  EXPECT_FALSE(detectChessboard(bad, b));
}

TEST(Intrinsics, RecoversABrownConradyLens) {
  const BoardSpec b;
  const lens::Lens truth = truePinhole();
  int found = 0;
  const auto views = renderViews(truth, b, boardPoses(truth, kW, kH, b, 15), &found);
  ASSERT_GE(found, 13);
  auto cal = calibrateIntrinsics(kW, kH, b, views, {});
  ASSERT_TRUE(cal) << cal.error().message;
  const auto& e = cal->lens.brown;
  const auto& t = truth.brown;
  EXPECT_NEAR(e.fx / t.fx, 1.0, 5e-4);
  EXPECT_NEAR(e.fy / t.fy, 1.0, 5e-4);
  // (The principal point trades off against the boards' rotations: 0.5 px here, 2.8 sigma.)
  EXPECT_NEAR(e.cx, t.cx, 1.0);
  EXPECT_NEAR(e.cy, t.cy, 1.0);
  EXPECT_NEAR(e.k1, t.k1, 0.005);
  EXPECT_NEAR(e.k2, t.k2, 0.02);
  EXPECT_NEAR(e.p1, t.p1, 3e-4);
  EXPECT_NEAR(e.p2, t.p2, 3e-4);
  EXPECT_EQ(e.k3, 0.0);  // held by default
  std::printf("fx %.4f (truth %.4f) +- %.4f, cx %.3f (%.3f) +- %.3f, cy %.3f (%.3f) +- %.3f\n",
              e.fx, t.fx, cal->lens_std[0], e.cx, t.cx, cal->lens_std[2], e.cy, t.cy,
              cal->lens_std[3]);
  EXPECT_LT(cal->rms_px, 0.1);
  EXPECT_TRUE(cal->covariance_ok);
  // The reported deviations are plausible: positive, and the truth within 6 of them (the
  // detector's small bias is not in the noise model).
  EXPECT_GT(cal->lens_std[0], 0.0);
  EXPECT_LT(std::abs(e.fx - t.fx), 6 * cal->lens_std[0] + 0.05);
  EXPECT_TRUE(cal->unobservable.empty());
  EXPECT_TRUE(cal->diagnostics.empty()) << cal->diagnostics.front();
  EXPECT_GT(cal->coverage, 0.6);
}

TEST(Intrinsics, RecoversAFisheyeLens) {
  const BoardSpec b;
  const lens::Lens truth = trueFisheye();
  int found = 0;
  const auto views = renderViews(truth, b, boardPoses(truth, kW, kH, b, 15), &found);
  ASSERT_GE(found, 12);
  IntrinsicsOptions o;
  o.model = lens::Lens::Model::kFisheye;
  auto cal = calibrateIntrinsics(kW, kH, b, views, o);
  ASSERT_TRUE(cal) << cal.error().message;
  const auto& e = cal->lens.fisheye;
  const auto& t = truth.fisheye;
  EXPECT_NEAR(e.f / t.f, 1.0, 5e-4);
  EXPECT_NEAR(e.cx, t.cx, 1.0);
  EXPECT_NEAR(e.cy, t.cy, 1.0);
  EXPECT_NEAR(e.k1, t.k1, 0.005);
  EXPECT_LT(cal->rms_px, 0.1);
  std::printf("f %.4f (truth %.4f) +- %.4f, cx %.3f (%.3f), cy %.3f (%.3f), k1 %.5f (%.5f)\n", e.f,
              t.f, cal->lens_std[0], e.cx, t.cx, e.cy, t.cy, e.k1, t.k1);
}

TEST(Intrinsics, TooFewViewsIsAnError) {
  const BoardSpec b;
  const lens::Lens truth = truePinhole();
  const auto views = renderViews(truth, b, boardPoses(truth, kW, kH, b, 2));
  auto cal = calibrateIntrinsics(kW, kH, b, views, {});
  ASSERT_FALSE(cal);
  EXPECT_NE(cal.error().message.find("at least 3 views"), std::string::npos) << cal.error().message;
  std::vector<BoardView> wrong = {{"a", {}}, {"b", {}}, {"c", {}}};
  auto w = calibrateIntrinsics(kW, kH, b, wrong, {});
  ASSERT_FALSE(w);
  EXPECT_NE(w.error().message.find("view a has 0 corners"), std::string::npos);
}

TEST(Intrinsics, ViewsFacingTheCameraAreFlagged) {
  const BoardSpec b;
  const lens::Lens truth = truePinhole();
  auto poses = boardPoses(truth, kW, kH, b, 9);
  Eigen::Matrix3d r0;
  r0.col(0) = Eigen::Vector3d(0, -1, 0);
  r0.col(1) = Eigen::Vector3d(0, 0, -1);
  r0.col(2) = Eigen::Vector3d(1, 0, 0);
  for (auto& p : poses) {
    const Eigen::Vector3d centre = p.board_to_camera * Eigen::Vector3d(100, 62.5, 0) + p.t_mm;
    p.board_to_camera = r0;
    p.t_mm = centre - r0 * Eigen::Vector3d(100, 62.5, 0);
  }
  const auto views = renderViews(truth, b, poses);
  ASSERT_GE(views.size(), 3u);
  auto cal = calibrateIntrinsics(kW, kH, b, views, {});
  ASSERT_TRUE(cal) << cal.error().message;
  bool flagged = false;
  for (const auto& d : cal->diagnostics)
    flagged |= d.find("facing the camera") != std::string::npos;
  EXPECT_TRUE(flagged);
}

TEST(Intrinsics, ABadViewIsNamed) {
  const BoardSpec b;
  const lens::Lens truth = truePinhole();
  auto views = renderViews(truth, b, boardPoses(truth, kW, kH, b, 12));
  ASSERT_GE(views.size(), 10u);
  // A bent or blurred board: corners scattered by a few pixels.
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0, 2.0);
  for (auto& c : views[3].corners) c += Eigen::Vector2d(g(rng), g(rng));
  auto cal = calibrateIntrinsics(kW, kH, b, views, {});
  ASSERT_TRUE(cal) << cal.error().message;
  for (const auto& v : cal->views) std::printf("%s %.3f\n", v.name.c_str(), v.rms_px);
  for (const auto& d : cal->diagnostics) std::printf("%s\n", d.c_str());
  bool named = false;
  for (const auto& d : cal->diagnostics) {
    named |= d.find("view " + views[3].name + ":") != std::string::npos;
  }
  EXPECT_TRUE(named);
  // Left out, it does not pull the lens.
  EXPECT_EQ(cal->views.size(), views.size() - 1);
  EXPECT_NEAR(cal->lens.brown.fx / truth.brown.fx, 1.0, 5e-4);
}

using fixtures::CliRun;
CliRun run(const std::vector<std::string>& args) { return fixtures::runCalib(args); }

TEST(IntrinsicsCli, SimulatedBoardsThroughTheTool) {
  const fs::path dir =
      fs::temp_directory_path() / ("relcam-intrinsics-cli-" + std::to_string(getpid()));
  fs::remove_all(dir);
  const CliRun sim = run({"simulate-board", "--out", dir.string(), "--views", "12"});
  ASSERT_EQ(sim.rc, 0) << sim.err;
  EXPECT_TRUE(fs::exists(dir / "board-11.png"));
  // A file that is not a board among the images: listed, not fatal.
  {
    GrayImage blank{kW, kH, std::vector<std::uint8_t>(kW * kH, 200)};
    ASSERT_TRUE(writeGrayPng(dir / "board-99.png", blank));
  }
  const fs::path cal_path = dir / "lens.yaml";
  const CliRun r = run({"intrinsics", dir.string(), "--board", "9x6", "--square-mm", "25", "--out",
                        cal_path.string()});
  ASSERT_EQ(r.rc, 0) << r.err << r.out;
  EXPECT_NE(r.out.find("fx"), std::string::npos);
  EXPECT_NE(r.out.find("no 9x6 board found in 1 of 13 images (board-99.png)"), std::string::npos)
      << r.out;
  auto truth = readCalibration(dir / "truth.yaml");
  auto got = readCalibration(cal_path);
  ASSERT_TRUE(truth) << truth.error().message;
  ASSERT_TRUE(got) << got.error().message;
  EXPECT_EQ(got->width, kW);
  EXPECT_NEAR(got->lens.brown.fx / truth->lens.brown.fx, 1.0, 5e-4);
  EXPECT_NEAR(got->lens.brown.k1, truth->lens.brown.k1, 0.005);
  EXPECT_GT(got->lens_std[0], 0.0);
  // report on a lens-only file: no kinematics, no plate advice.
  const CliRun rep = run({"report", cal_path.string()});
  ASSERT_EQ(rep.rc, 0) << rep.err;
  EXPECT_NE(rep.out.find("kinematics: all held"), std::string::npos) << rep.out;
  EXPECT_NE(rep.out.find("was held, not estimated"), std::string::npos) << rep.out;
  EXPECT_NE(rep.out.find("fx"), std::string::npos) << rep.out;
  // --strict turns the finding into exit 3; the file is still written.
  fs::remove(cal_path);
  const CliRun s = run({"intrinsics", dir.string(), "--out", cal_path.string(), "--strict"});
  EXPECT_EQ(s.rc, 3) << s.err;
  EXPECT_TRUE(fs::exists(cal_path));
  // Errors: a bad board, an unknown parameter, a missing input.
  const CliRun bad =
      run({"intrinsics", dir.string(), "--board", "9by6", "--out", cal_path.string()});
  EXPECT_EQ(bad.rc, 2);
  EXPECT_NE(bad.err.find("COLSxROWS"), std::string::npos) << bad.err;
  const CliRun unk = run({"intrinsics", dir.string(), "--free", "k9", "--out", cal_path.string()});
  EXPECT_EQ(unk.rc, 2);
  EXPECT_NE(unk.err.find("unknown lens parameter \"k9\""), std::string::npos) << unk.err;
  const CliRun none = run({"intrinsics", (dir / "nothing").string(), "--out", cal_path.string()});
  EXPECT_EQ(none.rc, 1);
  EXPECT_NE(none.err.find("no such file or directory"), std::string::npos) << none.err;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace relcam::calib
