#include "relcam/daemon/cli.h"

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <numbers>
#include <sstream>
#include <vector>

namespace relcam::cli {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

struct Run {
  int rc;
  std::string out, err;
};

Run run(std::vector<std::string> args, const std::string& input = "") {
  args.insert(args.begin(), "relcam");
  std::vector<const char*> argv;
  for (auto& a : args) argv.push_back(a.c_str());
  std::istringstream in(input);
  std::ostringstream out, err;
  const int rc = runCli(static_cast<int>(argv.size()), argv.data(), in, out, err);
  return {rc, out.str(), err.str()};
}

TEST(Cli, MapPrintsTheDocumentedCsv) {
  auto r = run({"map", "--metric", "schwarzschild", "--r-obs", "10"}, "0\n1.0\n\n3.0\n");
  ASSERT_EQ(r.rc, 0) << r.err;
  std::istringstream s(r.out);
  std::string line;
  std::getline(s, line);
  EXPECT_EQ(line, "theta_obs,theta_src,delta_phi,freq_ratio,status");
  std::getline(s, line);
  EXPECT_EQ(line, "0,0,0,1.1180339887498949,escaped");
  std::getline(s, line);
  EXPECT_THAT(line, HasSubstr(",escaped"));
  std::getline(s, line);
  EXPECT_EQ(line, "3,nan,nan,nan,captured");
}

TEST(Cli, MapMinkowskiMatchesTheClosedForm) {
  auto r = run({"map", "--metric", "minkowski", "--beta", "0.5"}, "1.5707963267948966\n");
  ASSERT_EQ(r.rc, 0);
  // cos theta_src = -beta at theta_obs = pi/2: theta_src = 2 pi / 3.
  EXPECT_THAT(r.out, HasSubstr("1.5707963267948966,2.094395102393195"));
}

TEST(Cli, BadInputLineIsNamed) {
  auto r = run({"map", "--metric", "kerr", "--a", "0.5", "--r-obs", "5"}, "0.1\n0.2\nabc\n");
  EXPECT_EQ(r.rc, 2);
  EXPECT_THAT(r.err, HasSubstr("stdin:3"));
  EXPECT_THAT(r.err, HasSubstr("abc"));
  EXPECT_EQ(r.out, "");  // nothing half-written
  r = run({"map", "--metric", "kerr", "--a", "0.5", "--r-obs", "5"}, "0.1\n4\n");
  EXPECT_EQ(r.rc, 2);
  EXPECT_THAT(r.err, HasSubstr("stdin:2"));
  EXPECT_THAT(r.err, HasSubstr("outside [0, pi]"));
}

TEST(Cli, OptionsAreCheckedAgainstTheMetric) {
  auto r = run({"map", "--metric", "schwarzschild"});
  EXPECT_EQ(r.rc, 2);
  EXPECT_THAT(r.err, HasSubstr("needs --r-obs"));
  r = run({"map", "--metric", "schwarzschild", "--r-obs", "10", "--beta", "0.3"});
  EXPECT_EQ(r.rc, 2);
  EXPECT_THAT(r.err, HasSubstr("--beta is not an option"));
  r = run({"map", "--metric", "schwarzschild", "--r-obs", "1.5"});
  EXPECT_EQ(r.rc, 2);
  EXPECT_THAT(r.err, HasSubstr("horizon"));
  r = run({"map", "--metric", "minkowski", "--beta", "1"});
  EXPECT_EQ(r.rc, 2);
  r = run({"map", "--metric", "wormhole"});
  EXPECT_EQ(r.rc, 2);
  EXPECT_THAT(r.err, HasSubstr("unknown metric"));
  r = run({"map", "--metric", "alcubierre", "--v", "2", "--integrator", "closed-form"});
  EXPECT_EQ(r.rc, 2);
  EXPECT_THAT(r.err, HasSubstr("no closed form"));
}

TEST(Cli, IntegratorsAgreeOnTheWarp) {
  const std::string in = "0.3\n1.5707963267948966\n2.5\n";
  auto a = run({"map", "--metric", "alcubierre", "--v", "2", "--integrator", "rkf78"}, in);
  auto b = run({"map", "--metric", "alcubierre", "--v", "2", "--integrator", "dopri5",
                "--tolerance", "1e-12"},
               in);
  auto c = run({"map", "--metric", "alcubierre", "--v", "2", "--integrator", "dop853",
                "--tolerance", "1e-12"},
               in);
  ASSERT_EQ(a.rc, 0) << a.err;
  ASSERT_EQ(b.rc, 0) << b.err;
  ASSERT_EQ(c.rc, 0) << c.err;
  EXPECT_THAT(a.out, HasSubstr("1.5707963267948966,1.5707963267948966,0,1"));
  EXPECT_THAT(c.out, HasSubstr("1.5707963267948966,1.5707963267948966,0,1"));
  // The two Dormand-Prince pairs agree on theta_src (second column) to 1e-10.
  auto column = [](const std::string& csv, int col) {
    std::vector<double> v;
    std::istringstream s(csv);
    std::string line;
    std::getline(s, line);  // header
    while (std::getline(s, line)) {
      std::istringstream f(line);
      std::string x;
      for (int k = 0; k <= col; ++k) std::getline(f, x, ',');
      v.push_back(std::stod(x));
    }
    return v;
  };
  const auto sb = column(b.out, 1), sc = column(c.out, 1);
  ASSERT_EQ(sb.size(), 3u);
  ASSERT_EQ(sc.size(), 3u);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(sb[i], sc[i], 1e-10) << i;
}

TEST(Cli, MapBatchesLongInputWithTheSameResults) {
  // 600 rays cross the 256-ray blocks in which map evaluates (the warp's lanes); every line
  // equals the line that a run with that ray alone prints.
  std::string in;
  for (int i = 0; i < 600; ++i) in += fmt::format("{:.17g}\n", 3.14159 * i / 599.0);
  auto all = run({"map", "--metric", "alcubierre", "--v", "2"}, in);
  ASSERT_EQ(all.rc, 0) << all.err;
  std::vector<std::string> lines;
  std::istringstream s(all.out);
  for (std::string l; std::getline(s, l);) lines.push_back(l);
  ASSERT_EQ(lines.size(), 601u);
  for (int i : {0, 255, 256, 257, 511, 512, 599}) {
    auto one = run({"map", "--metric", "alcubierre", "--v", "2"},
                   fmt::format("{:.17g}\n", 3.14159 * i / 599.0));
    ASSERT_EQ(one.rc, 0) << one.err;
    EXPECT_THAT(one.out, HasSubstr(lines[static_cast<std::size_t>(i) + 1] + "\n")) << i;
  }
}

TEST(Cli, HelpExplainsUnits) {
  auto r = run({"map", "--help"});
  EXPECT_EQ(r.rc, 0);
  EXPECT_THAT(r.out, HasSubstr("units of M"));
  EXPECT_THAT(r.out, HasSubstr("radians"));
}

TEST(Cli, LutBuildAndInfo) {
  const auto path = std::filesystem::temp_directory_path() / "relcam-cli-test.lut";
  auto r = run({"lut", "--metric", "schwarzschild", "--r-obs", "6", "--budget-px", "0.1",
                "--fov-deg", "60", "--width", "1920", "--out", path.string()});
  ASSERT_EQ(r.rc, 0) << r.err;
  auto i = run({"lut", "--info", path.string()});
  ASSERT_EQ(i.rc, 0) << i.err;
  EXPECT_THAT(i.out, HasSubstr("\"metric\": \"schwarzschild\""));
  EXPECT_THAT(i.out, HasSubstr("\"budget_px\": 0.1"));
  EXPECT_THAT(i.out, HasSubstr("max_error_rad"));
  // Budget given twice, or not at all, is a usage error.
  auto bad = run({"lut", "--metric", "schwarzschild", "--r-obs", "6", "--budget-rad", "1e-6",
                  "--budget-px", "1", "--out", path.string()});
  EXPECT_EQ(bad.rc, 2);
  auto corrupt_path = path.string() + ".bad";
  std::filesystem::copy_file(path, corrupt_path, std::filesystem::copy_options::overwrite_existing);
  std::filesystem::resize_file(corrupt_path, 100);
  auto c = run({"lut", "--info", corrupt_path});
  EXPECT_EQ(c.rc, 1);
  EXPECT_THAT(c.err, HasSubstr(corrupt_path));
  std::filesystem::remove(path);
  std::filesystem::remove(corrupt_path);
}

}  // namespace
}  // namespace relcam::cli

namespace relcam::cli {
namespace {

TEST(CliRender, BadRequestsAreUsageErrorsThatNameTheOption) {
  const std::vector<std::string> base = {"render",     "--panorama", "grid:256", "--metric",
                                         "alcubierre", "--v",        "2"};
  struct Bad {
    std::vector<std::string> extra;
    const char* says;
  } bads[] = {{{"--size", "12x", "--out", "x.png"}, "--size"},
              {{"--filter", "blurry", "--out", "x.png"}, "unknown filter"},
              {{"--out", "x.tiff"}, ".exr or .png"},
              {{"--keyframe", "v=1@0", "--out", "x.png"}, "--frames"},
              {{"--frames", "3", "--keyframe", "v=1@7", "--out", "d/"}, "outside [0, 1]"},
              {{"--boost", "1.5,0,0", "--out", "x.png"}, "--boost"},
              {{"--camera", "orthographic", "--out", "x.png"}, "unknown camera"},
              {{"--gl-platform", "glx", "--out", "x.png"}, "auto, osmesa or egl"}};
  for (const Bad& b : bads) {
    std::vector<std::string> args = base;
    args.insert(args.end(), b.extra.begin(), b.extra.end());
    const auto r = run(args);
    EXPECT_EQ(r.rc, 2) << b.says;
    EXPECT_THAT(r.err, HasSubstr(b.says));
  }
  const auto missing = run({"render", "--panorama", "/nonexistent.exr", "--metric", "minkowski",
                            "--beta", "0.5", "--out", "x.png"});
  EXPECT_EQ(missing.rc, 2);
  EXPECT_THAT(missing.err, HasSubstr("/nonexistent.exr"));
}

TEST(CliRender, WritesAFrameWithItsMetadata) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("relcam_cli_render_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string exr = (dir / "f.exr").string();
  const auto r =
      run({"render", "--panorama", "grid:512", "--metric", "schwarzschild", "--r-obs", "6",
           "--size", "96x54", "--look", "180,0", "--filter", "footprint", "--out", exr, "--quiet"});
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("f.exr"));
  ASSERT_TRUE(std::filesystem::exists(exr));
  EXPECT_GT(std::filesystem::file_size(exr), 1000u);
  std::filesystem::remove_all(dir);
}

TEST(CliPlan, PlansFewerShotsForAForwardWarpViewAndReportsJson) {
  const auto r = run({"plan", "--metric", "alcubierre", "--v", "5", "--size", "160x90", "--json"});
  ASSERT_EQ(r.rc, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_LT(j.at("shots").get<int>(), j.at("full_sphere_shots").get<int>());
  EXPECT_GT(j.at("saving").get<double>(), 0.0);
  EXPECT_LT(j.at("capture_s").get<double>(), j.at("full_sphere_capture_s").get<double>());
  EXPECT_GT(j.at("coverage").get<double>(), 0.0);
  EXPECT_LT(j.at("coverage").get<double>(), 0.5);
  const int w = j.at("panorama").at("width").get<int>();
  EXPECT_EQ(w % 64, 0);
  EXPECT_EQ(j.at("panorama").at("height").get<int>(), w / 2);
  // Human-readable form, the mask as an image and the plan as JSON.
  const auto dir =
      std::filesystem::temp_directory_path() / ("relcam_cli_plan_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string png = (dir / "mask.png").string(), plan = (dir / "plan.json").string();
  const auto t =
      run({"plan", "--metric", "schwarzschild", "--r-obs", "6", "--size", "160x90", "--look",
           "180,0", "--fov-deg", "120", "--mask-png", png, "--plan-json", plan});
  ASSERT_EQ(t.rc, 0) << t.err;
  EXPECT_THAT(t.out, HasSubstr("shots:"));
  EXPECT_THAT(t.out, HasSubstr("every direction is seen"));
  EXPECT_THAT(t.out, HasSubstr("saves 0"));
  EXPECT_GT(std::filesystem::file_size(png), 100u);
  EXPECT_GT(std::filesystem::file_size(plan), 100u);
  std::filesystem::remove_all(dir);
}

TEST(CliPlan, SaysWhetherTheLensResolvesTheRecommendedWidth) {
  // 70 deg over 1280 px: one texel per pixel at the centre is ceil(2 pi 640 / tan 35 deg) wide.
  const int lens =
      int(std::ceil(2 * std::numbers::pi * 640 / std::tan(35 * std::numbers::pi / 180)));
  const auto big =
      run({"plan", "--metric", "alcubierre", "--v", "5", "--size", "960x540", "--lens-hfov", "70",
           "--lens-vfov", "43", "--lens-width", "1280", "--json"});
  ASSERT_EQ(big.rc, 0) << big.err;
  const auto j = nlohmann::json::parse(big.out);
  EXPECT_EQ(j.at("lens").at("width_px"), 1280);
  EXPECT_EQ(j.at("panorama").at("lens_width").get<int>(), lens);
  const int w = j.at("panorama").at("width").get<int>();
  ASSERT_GT(w, lens);  // 960 px over 90 deg, magnified: finer than this lens
  const double hfov = j.at("panorama").at("hfov_deg_for_width").get<double>();
  EXPECT_LT(hfov, 70.0);
  // That field of view puts w texels around: 2 pi (640 / tan(hfov / 2)) = w.
  EXPECT_NEAR(2 * std::numbers::pi * 640 / std::tan(hfov * std::numbers::pi / 360), w, 1e-6 * w);
  EXPECT_THAT(j.at("panorama").at("advice").get<std::string>(), HasSubstr("less than"));
  const auto small = run({"plan", "--metric", "alcubierre", "--v", "5", "--size", "160x90",
                          "--lens-hfov", "70", "--lens-width", "1280"});
  ASSERT_EQ(small.rc, 0) << small.err;
  EXPECT_THAT(small.out, HasSubstr("keeps every detail"));
  // The render's filter sets the texels a footprint: ss4 needs twice the width.
  const auto ss4 = run({"plan", "--metric", "alcubierre", "--v", "5", "--size", "160x90",
                        "--filter", "ss4", "--json"});
  const auto bil =
      run({"plan", "--metric", "alcubierre", "--v", "5", "--size", "160x90", "--json"});
  ASSERT_EQ(ss4.rc, 0) << ss4.err;
  ASSERT_EQ(bil.rc, 0) << bil.err;
  const auto j4 = nlohmann::json::parse(ss4.out), j1 = nlohmann::json::parse(bil.out);
  EXPECT_EQ(j4.at("texels_per_footprint").get<double>(), 3.0);
  EXPECT_EQ(j1.at("texels_per_footprint").get<double>(), 1.5);
  EXPECT_NEAR(j4.at("panorama").at("width").get<int>(),
              2 * j1.at("panorama").at("width").get<int>(), 64);
  // Without a pixel count there is no advice.
  const auto none = run({"plan", "--metric", "alcubierre", "--v", "5", "--size", "160x90"});
  ASSERT_EQ(none.rc, 0) << none.err;
  EXPECT_THAT(none.out, Not(HasSubstr("lens:")));
}

TEST(CliPlan, BadRequestsAreUsageErrors) {
  const auto a = run({"plan", "--metric", "alcubierre", "--v", "5", "--size", "10"});
  EXPECT_EQ(a.rc, 2);
  EXPECT_THAT(a.err, HasSubstr("--size"));
  const auto b = run({"plan", "--metric", "alcubierre", "--v", "5", "--keyframe", "v=1@0"});
  EXPECT_EQ(b.rc, 2);
  EXPECT_THAT(b.err, HasSubstr("--frames"));
  const auto c = run({"plan", "--metric", "alcubierre", "--v", "5", "--overlap", "2"});
  EXPECT_EQ(c.rc, 2);
}

}  // namespace
}  // namespace relcam::cli
