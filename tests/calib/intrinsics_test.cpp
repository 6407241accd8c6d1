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
    if (c) views.push_back({"view-" + std::to_string(i), std::move(*c), {}});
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

BoardSpec charucoSpec() {
  BoardSpec b;
  b.kind = BoardSpec::Kind::kCharuco;
  return b;  // 9 x 6 inner corners: 10 x 7 squares, 35 markers of DICT_5X5_100
}

// A ChArUco board's corners are identified (each id's corner where the lens puts it) and
// located as finely as the chessboard's, also where part of the board is out of the frame,
// which the chessboard's detector refuses.
TEST(Intrinsics, CharucoCornersAreIdentifiedAlsoOnABoardPartlyOutOfTheFrame) {
  const BoardSpec b = charucoSpec();
  ASSERT_EQ(charucoSpecError(b), "");
  const lens::Lens l = truePinhole();
  auto poses = boardPoses(l, kW, kH, b, 6);
  // The last three pushed a third of the way out of the frame (left, right, down).
  poses[3].t_mm.y() += 140;
  poses[4].t_mm.y() -= 140;
  poses[5].t_mm.z() -= 150;
  double worst = 0, sum2 = 0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < poses.size(); ++i) {
    const GrayImage img = renderBoard(l, kW, kH, b, poses[i], 1.0, 3 + i);
    const auto v = detectCharuco(img, b);
    ASSERT_TRUE(v) << "view " << i;
    const auto truth = projectBoard(l, b, poses[i]);
    std::printf("view %zu: %zu of %d corners\n", i, v->ids.size(), b.count());
    EXPECT_GE(v->ids.size(), 12u) << "view " << i;
    if (i >= 3) {
      EXPECT_FALSE(detectChessboard(img, b)) << "view " << i;
    }
    for (std::size_t k = 0; k < v->ids.size(); ++k) {
      const auto& t = truth[static_cast<std::size_t>(v->ids[k])];
      ASSERT_TRUE(t);
      const double e = (v->corners[k] - *t).norm();
      worst = std::max(worst, e);
      sum2 += e * e;
      ++n;
    }
  }
  const double rms = std::sqrt(sum2 / static_cast<double>(n));
  std::printf("ChArUco: %zu corners, error RMS %.3f px, max %.3f px\n", n, rms, worst);
  // Measured: 198 corners (50, 47, 35 of 54 on the whole boards; 15, 15, 36 on the clipped
  // ones), RMS 0.079 px, max 0.24 px: twice the chessboard's RMS (0.037 px above), as the
  // saddle's window must stay clear of the markers (0.6 of a square).
  EXPECT_LT(rms, 0.11);
  EXPECT_LT(worst, 0.35);
  // Bad specs are named, and detect nothing.
  BoardSpec big = b;
  big.cols = 15;
  big.rows = 15;
  EXPECT_NE(charucoSpecError(big).find("more than"), std::string::npos) << charucoSpecError(big);
  BoardSpec unknown = b;
  unknown.dictionary = "DICT_9X9";
  EXPECT_NE(charucoSpecError(unknown).find("unknown"), std::string::npos);
  EXPECT_FALSE(detectCharuco(renderBoard(l, kW, kH, b, poses[0]), unknown));
  GrayImage blank{kW, kH, std::vector<std::uint8_t>(kW * kH, 128)};
  EXPECT_FALSE(detectCharuco(blank, b));
}

// The lens from ChArUco views, a third of them partly out of the frame (the corners reach the
// image's edges, where the distortion is largest).
TEST(Intrinsics, RecoversABrownConradyLensFromCharucoViews) {
  const BoardSpec b = charucoSpec();
  const lens::Lens truth = truePinhole();
  auto poses = boardPoses(truth, kW, kH, b, 24);
  for (std::size_t i = 0; i < poses.size(); i += 3) poses[i].t_mm.y() += (i % 2 ? 120 : -120);
  std::vector<BoardView> views;
  std::size_t partial = 0;
  for (std::size_t i = 0; i < poses.size(); ++i) {
    auto v = detectCharuco(renderBoard(truth, kW, kH, b, poses[i], 1.0, 10 + i), b);
    if (!v) continue;
    partial += v->ids.size() < static_cast<std::size_t>(b.count());
    v->name = "view-" + std::to_string(i);
    views.push_back(std::move(*v));
  }
  ASSERT_GE(views.size(), 22u);
  EXPECT_GE(partial, 8u);
  auto cal = calibrateIntrinsics(kW, kH, b, views, {});
  ASSERT_TRUE(cal) << cal.error().message;
  const auto& e = cal->lens.brown;
  const auto& t = truth.brown;
  std::printf("ChArUco: fx %.4f (truth %.4f) +- %.4f, k1 %.5f (%.5f), RMS %.3f px\n", e.fx, t.fx,
              cal->lens_std[0], e.k1, t.k1, cal->rms_px);
  // Measured (24 views, 8 of them clipped): fx -0.035 %, fy -0.056 % (sigma 0.05 %: the
  // corners' scatter is twice the chessboard's), k1 -0.11991, RMS 0.080 px.
  EXPECT_NEAR(e.fx / t.fx, 1.0, 8e-4);
  EXPECT_NEAR(e.fy / t.fy, 1.0, 8e-4);
  EXPECT_LT(std::abs(e.fx - t.fx), 4 * cal->lens_std[0]);
  EXPECT_NEAR(e.cx, t.cx, 1.0);
  EXPECT_NEAR(e.cy, t.cy, 1.0);
  EXPECT_NEAR(e.k1, t.k1, 0.005);
  EXPECT_NEAR(e.k2, t.k2, 0.02);
  EXPECT_LT(cal->rms_px, 0.12);
  EXPECT_TRUE(cal->covariance_ok);
  // A view with a repeated id is refused by name.
  auto bad = views;
  bad[0].ids[1] = bad[0].ids[0];
  auto r = calibrateIntrinsics(kW, kH, b, bad, {});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("is repeated"), std::string::npos) << r.error().message;
  // Off the board, unpaired, or all on one row of the board: refused by name.
  bad = views;
  bad[1].ids[0] = b.count();
  r = calibrateIntrinsics(kW, kH, b, bad, {});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("not on the 9x6 board"), std::string::npos) << r.error().message;
  bad = views;
  bad[1].ids.pop_back();
  r = calibrateIntrinsics(kW, kH, b, bad, {});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("corners and"), std::string::npos) << r.error().message;
  bad = views;
  // The longest row of corners any view has.
  BoardView row{"row", {}, {}};
  std::size_t at = 0;
  for (std::size_t v = 0; v < views.size(); ++v) {
    for (int j = 0; j < b.rows; ++j) {
      BoardView one{"row", {}, {}};
      for (std::size_t k = 0; k < views[v].ids.size(); ++k) {
        if (views[v].ids[k] / b.cols == j) {
          one.ids.push_back(views[v].ids[k]);
          one.corners.push_back(views[v].corners[k]);
        }
      }
      if (one.ids.size() > row.ids.size()) {
        row = one;
        at = v;
      }
    }
  }
  ASSERT_GE(row.ids.size(), 6u);
  bad[at] = row;
  r = calibrateIntrinsics(kW, kH, b, bad, {});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("lie on one line"), std::string::npos) << r.error().message;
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
  std::vector<BoardView> wrong = {{"a", {}, {}}, {"b", {}, {}}, {"c", {}, {}}};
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

TEST(IntrinsicsCli, CharucoBoardsThroughTheTool) {
  const fs::path dir =
      fs::temp_directory_path() / ("relcam-charuco-cli-" + std::to_string(getpid()));
  fs::remove_all(dir);
  const CliRun sim =
      run({"simulate-board", "--out", dir.string(), "--views", "12", "--pattern", "charuco"});
  ASSERT_EQ(sim.rc, 0) << sim.err;
  const fs::path cal_path = dir / "lens.yaml";
  const CliRun r =
      run({"intrinsics", dir.string(), "--pattern", "charuco", "--out", cal_path.string()});
  ASSERT_EQ(r.rc, 0) << r.err << r.out;
  EXPECT_NE(r.err.find(" of 54 corners"), std::string::npos) << r.err;
  auto truth = readCalibration(dir / "truth.yaml");
  auto got = readCalibration(cal_path);
  ASSERT_TRUE(truth && got);
  EXPECT_NEAR(got->lens.brown.fx / truth->lens.brown.fx, 1.0, 1e-3);
  EXPECT_NEAR(got->lens.brown.k1, truth->lens.brown.k1, 0.005);
  // A dictionary OpenCV does not have, or one too small for the board: exit 2, named.
  const CliRun bad = run({"intrinsics", dir.string(), "--pattern", "charuco", "--dictionary",
                          "DICT_3X3", "--out", cal_path.string()});
  EXPECT_EQ(bad.rc, 2);
  EXPECT_NE(bad.err.find("unknown ArUco dictionary \"DICT_3X3\""), std::string::npos) << bad.err;
  const CliRun small = run({"intrinsics", dir.string(), "--pattern", "charuco", "--dictionary",
                            "DICT_4X4_50", "--board", "11x8", "--out", cal_path.string()});
  EXPECT_EQ(small.rc, 2);
  EXPECT_NE(small.err.find("more than DICT_4X4_50's 50"), std::string::npos) << small.err;
  fs::remove_all(dir);
}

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
