// `relcam rig ...` and `relcam capture ...` in-process (daemon/src/cli_rig.cpp), on the
// simulated rig from config/rig-sim.yaml.

#include <gtest/gtest.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <functional>
#include <optional>
#include <sstream>

#include "relcam/common/atomic_file.h"
#include "relcam/rig/capture_set.h"
#include "relcam/rig/sim_scene.h"

namespace relcam::cli {
std::function<std::optional<int>()> addRigCommands(CLI::App& app, std::ostream& out,
                                                   std::ostream& err);
}

namespace relcam {
namespace {

namespace fs = std::filesystem;

struct Result {
  int rc = -1;
  std::string out, err;
};

Result run(std::vector<std::string> args) {
  std::ostringstream out, err;
  CLI::App app{"relcam"};
  app.require_subcommand(1);
  auto runner = cli::addRigCommands(app, out, err);
  std::vector<const char*> argv{"relcam"};
  for (const auto& a : args) argv.push_back(a.c_str());
  Result r;
  try {
    app.parse(static_cast<int>(argv.size()), argv.data());
  } catch (const CLI::ParseError& e) {
    r.rc = app.exit(e, out, err) == 0 ? 0 : 2;
    r.out = out.str();
    r.err = err.str();
    return r;
  }
  auto rc = runner();
  r.rc = rc.value_or(-1);
  r.out = out.str();
  r.err = err.str();
  return r;
}

const std::string kSim = std::string(RELCAM_SOURCE_DIR) + "/config/rig-sim.yaml";

TEST(CliRig, StatusMovePark) {
  auto s = run({"rig", "status", "--rig", kSim});
  EXPECT_EQ(s.rc, 0) << s.err;
  EXPECT_NE(s.out.find("latched errors: none"), std::string::npos) << s.out;
  // A fresh simulated head has had no target yet: no made-up angle (pan -270 / tilt -135).
  EXPECT_NE(s.out.find("no position yet"), std::string::npos) << s.out;
  EXPECT_EQ(s.out.find("-270"), std::string::npos) << s.out;
  auto m = run({"rig", "move", "--rig", kSim, "--pan", "45", "--tilt", "-10"});
  EXPECT_EQ(m.rc, 0) << m.err;
  EXPECT_NE(m.out.find("pan 45.0"), std::string::npos) << m.out;
  auto bad = run({"rig", "move", "--rig", kSim, "--pan", "45", "--tilt", "-100"});
  EXPECT_EQ(bad.rc, 2);
  EXPECT_NE(bad.err.find("soft limits"), std::string::npos) << bad.err;
  auto p = run({"rig", "park", "--rig", kSim});
  EXPECT_EQ(p.rc, 0) << p.err;
  EXPECT_NE(p.out.find("tilt -90.0"), std::string::npos) << p.out;
}

TEST(CliRig, SceneCameraCaptureWritesGroundTruth) {
  const std::string rig_file = std::string(RELCAM_SOURCE_DIR) + "/config/rig-sim-scene.yaml";
  const auto dir = fs::temp_directory_path() / ("relcam-cli-scene-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  auto s = run({"rig", "status", "--rig", rig_file});
  EXPECT_EQ(s.rc, 0) << s.err;
  auto r =
      run({"capture", "--rig", rig_file, "--plan", "region:-20:20:-5:5", "--out", dir.string()});
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("ground truth: "), std::string::npos) << r.out;
  auto set = rig::readCaptureSet(dir);
  ASSERT_TRUE(set) << set.error().message;
  auto gt = rig::readGroundTruth(dir);
  ASSERT_TRUE(gt) << gt.error().message;
  ASSERT_EQ(gt->shots.size(), set->shots.size());
  ASSERT_FALSE(gt->shots.empty());
  EXPECT_EQ(gt->kinematics.camera_offset_mm[0], 8.0);
  for (std::size_t i = 0; i < gt->shots.size(); ++i) {
    EXPECT_EQ(gt->shots[i].file, set->shots[i].file);
    EXPECT_EQ(gt->shots[i].axes.pan_deg, set->shots[i].truth->pan_deg);
    rig::CameraPose p =
        rig::cameraPose(gt->kinematics, gt->shots[i].axes.pan_deg, gt->shots[i].axes.tilt_deg);
    // The rig has a dolly: the head sits where the rail's true position (its noise too) puts it.
    ASSERT_TRUE(gt->shots[i].axes.dolly_mm);
    EXPECT_LT(std::abs(*gt->shots[i].axes.dolly_mm), 0.2);
    const auto& d = gt->render.at("dolly_direction");
    p.centre_mm += *gt->shots[i].axes.dolly_mm *
                   Eigen::Vector3d(d[0].get<double>(), d[1].get<double>(), d[2].get<double>());
    EXPECT_LT((p.centre_mm - gt->shots[i].pose.centre_mm).norm(), 1e-12);
    EXPECT_GT(p.centre_mm.norm(), 5.0);  // the 8 mm offset is there
  }
  fs::remove_all(dir);
}

TEST(CliRig, CaptureWritesAValidSetAndResumes) {
  const auto dir = fs::temp_directory_path() / ("relcam-cli-capture-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  auto r = run({"capture", "--rig", kSim, "--plan", "region:-40:40:-15:15", "--out", dir.string()});
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("taken now"), std::string::npos) << r.out;
  auto set = rig::readCaptureSet(dir);
  ASSERT_TRUE(set) << set.error().message;
  EXPECT_TRUE(set->complete);
  ASSERT_FALSE(set->shots.empty());
  EXPECT_TRUE(set->shots[0].truth.has_value());
  auto again =
      run({"capture", "--rig", kSim, "--plan", "region:-40:40:-15:15", "--out", dir.string()});
  EXPECT_EQ(again.rc, 0) << again.err;
  EXPECT_NE(again.out.find("0 taken now"), std::string::npos) << again.out;
  auto refused = run({"capture", "--rig", kSim, "--plan", "region:-40:40:-15:15", "--out",
                      dir.string(), "--no-resume"});
  EXPECT_EQ(refused.rc, 2);
  fs::remove_all(dir);
}

TEST(CliRig, BadInputIsExitTwoWithFileLine) {
  const auto dir = fs::temp_directory_path() / ("relcam-cli-bad-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const auto cfg = dir / "rig.yaml";
  ASSERT_TRUE(writeFileAtomic(
      cfg, std::string_view("name: x\nmount:\n  driver: sim\n  axes: {}\n  bogus: 1\n")));
  auto r = run({"rig", "status", "--rig", cfg.string()});
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("rig.yaml:"), std::string::npos) << r.err;
  auto p = run({"capture", "--rig", kSim, "--plan", "zigzag", "--out", (dir / "o").string()});
  EXPECT_EQ(p.rc, 2);
  EXPECT_NE(p.err.find("--plan 'zigzag'"), std::string::npos) << p.err;
  auto d = run({"capture", "--rig", kSim, "--stops", "3", "--dolly-mm", "0:x", "--out",
                (dir / "o").string()});
  EXPECT_EQ(d.rc, 2);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace relcam
