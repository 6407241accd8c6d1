// Every example job in config/jobs/ runs through relcamd end to end, as a lab would run it:
// `relcam submit`, the daemon's spool and worker, done with its outputs. lab-capture.yaml is the
// README's main job (simulated rig, capture, stitch, render, movie). Label "examples": the dev
// run has it; the sanitizer run covers the same stages with the smaller jobs of relcamd_test.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "relcam/daemon/job.h"
#include "relcamd_fixture.h"
#include "test_util.h"

namespace {

using relcam::test::Relcamd;
using relcam::test::RelcamdTest;
using relcam::test::slurp;

std::vector<fs::path> exampleJobs() {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(fs::path(RELCAM_SOURCE_DIR) / "config/jobs")) {
    if (e.path().extension() == ".yaml") out.push_back(e.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

TEST_F(RelcamdTest, EveryExampleJobRunsThroughRelcamdToDone) {
  const fs::path config = fs::path(RELCAM_SOURCE_DIR) / "config";
  Relcamd d(dir_, {config});
  d.start();
  relcam::daemon::Roots roots;
  roots.inputs = {fs::path(RELCAM_SOURCE_DIR) / "data", config};
  roots = *roots.resolved();

  std::map<std::string, relcam::daemon::Job> jobs;  // by id
  for (const fs::path& file : exampleJobs()) {
    auto job = relcam::daemon::loadJob(file, roots, relcam::daemon::JobLimits{});
    ASSERT_TRUE(job) << job.error().describe();
    const std::string id = d.submit(file);
    ASSERT_FALSE(id.empty()) << file;
    jobs.emplace(id, *job);
  }
  ASSERT_GE(jobs.size(), 5u);
  ASSERT_TRUE(std::any_of(jobs.begin(), jobs.end(), [](const auto& j) {
    return j.second.capture && j.second.stitch;
  })) << "no example captures and stitches (the README's main job)";

  for (const auto& [id, job] : jobs) {
    SCOPED_TRACE(job.name);
    ASSERT_TRUE(d.waitFor(id, "done", 900.0)) << d.status(id).dump() << "\n" << slurp(d.log());
    const auto result =
        nlohmann::json::parse(slurp(d.state() / "spool/done" / (id + ".result.json")));
    EXPECT_EQ(result["status"], "done");
    EXPECT_EQ(result["figures"]["frames_done"], job.frames);
    const fs::path out = d.state() / "output" / id;
    for (int k = 0; k < job.frames; ++k) {
      if (job.outputs.png) {
        const fs::path png = out / fmt::format("frame_{:05d}.png", k);
        ASSERT_TRUE(fs::exists(png)) << png;
        EXPECT_GT(fs::file_size(png), 1000u) << png;
      }
      if (job.outputs.exr) {
        EXPECT_TRUE(fs::exists(out / fmt::format("frame_{:05d}.exr", k)));
      }
    }
    EXPECT_FALSE(fs::exists(out / fmt::format("frame_{:05d}.png", job.frames)));
    if (job.outputs.movie) {
      ASSERT_TRUE(fs::exists(out / "movie.mp4"));
      EXPECT_GT(fs::file_size(out / "movie.mp4"), 10000u);
    }
    // Every output the result names exists, and no temporary file is left under the outputs.
    for (const auto& name : result["outputs"]) {
      EXPECT_TRUE(fs::exists(out / name.get<std::string>())) << name;
    }
    for (const auto& e : fs::recursive_directory_iterator(out)) {
      EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << e.path();
    }
    if (job.capture) {
      // Every planned shot is on disk beside the capture set, and the stitch made a panorama
      // with its report.
      std::size_t shots = 0;
      for (const auto& e : fs::directory_iterator(out / "capture")) {
        if (e.path().filename().string().starts_with("shot-")) ++shots;
      }
      EXPECT_EQ(shots, result["figures"]["capture"]["shots"].get<std::size_t>());
      if (job.capture->plan != "render") {
        EXPECT_EQ(shots, job.capture->plan_shots);
      }
      const auto set = nlohmann::json::parse(slurp(out / "capture/capture.json"));
      EXPECT_TRUE(set.is_object());
      // One panorama per dolly stop (lab-dolly.yaml), or the one.
      const std::size_t stops = std::max<std::size_t>(1, job.capture->stops_mm.size());
      for (std::size_t k = 0; k < stops; ++k) {
        const std::string suffix = stops > 1 ? fmt::format("-stop{}", k) : "";
        EXPECT_GT(fs::file_size(out / ("panorama" + suffix + ".exr")), 100000u) << suffix;
        const auto report =
            nlohmann::json::parse(slurp(out / ("stitch-report" + suffix + ".json")));
        EXPECT_TRUE(report.is_object());
      }
      if (stops > 1) {
        EXPECT_EQ(result["figures"]["stitch"]["stops"].size(), stops) << result.dump();
      }
      // The width stitched at, and why.
      const auto& width = result["figures"]["stitch"]["panorama_width"];
      ASSERT_TRUE(width.is_object()) << result.dump();
      EXPECT_GE(width.value("width", 0), 64) << result.dump();
      EXPECT_FALSE(width.value("choice", "").empty()) << result.dump();
    }
  }
  std::string list;
  EXPECT_EQ(d.cli({"list"}, &list), 0);
  for (const auto& [id, job] : jobs) EXPECT_NE(list.find(id), std::string::npos) << list;
  EXPECT_TRUE(fs::is_empty(d.state() / "spool/failed"));
  ::kill(d.pid(), SIGTERM);
  EXPECT_EQ(d.wait(10.0), std::optional<int>(0));
}

}  // namespace
