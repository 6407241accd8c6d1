// Sequences: keyframes (parsing, interpolation, errors) and the streamed H.264 movie.
#include "relcam/render/movie.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "relcam/common/process.h"
#include "relcam/render/keyframes.h"

namespace relcam::render {
namespace {

namespace fs = std::filesystem;

TEST(Keyframes, InterpolatesLinearlyAndHoldsOutside) {
  auto k = parseKeyframes("v=0.8@0,v=5@1,yaw=10@0.5,yaw=30@0.75");
  ASSERT_TRUE(k.has_value()) << k.error().describe();
  EXPECT_DOUBLE_EQ(keyValue(k->at("v"), 0.0), 0.8);
  EXPECT_DOUBLE_EQ(keyValue(k->at("v"), 0.5), 2.9);
  EXPECT_DOUBLE_EQ(keyValue(k->at("yaw"), 0.1), 10.0);  // held before the first key
  EXPECT_DOUBLE_EQ(keyValue(k->at("yaw"), 0.625), 20.0);
  EXPECT_DOUBLE_EQ(keyValue(k->at("yaw"), 1.0), 30.0);  // and after the last
  FrameRenderer::Frame f;
  f.view.metric = physics::MetricParams::alcubierre(1.0);
  ASSERT_TRUE(applyKeyframes(*k, 0.5, f));
  EXPECT_DOUBLE_EQ(f.view.metric.v, 2.9);
  EXPECT_NEAR(f.settings.camera.yaw, degToRad(10.0), 1e-15);
}

TEST(Keyframes, RejectsBadInputWithTheItem) {
  for (const char* bad : {"v=1", "v=1@2", "speed=1@0", "v=x@0", "v=1@0,v=2@0", "v=1@0,,"}) {
    auto k = parseKeyframes(bad);
    ASSERT_FALSE(k.has_value()) << bad;
    EXPECT_FALSE(k.error().message.empty());
  }
  auto k = parseKeyframes("r-obs=1.5@1");  // below the horizon: caught when applied
  ASSERT_TRUE(k.has_value());
  FrameRenderer::Frame f;
  f.view.metric = physics::MetricParams::schwarzschild(6.0);
  EXPECT_FALSE(applyKeyframes(*k, 1.0, f).has_value());
}

Image gradient(int w, int h, float t) {
  Image img(w, h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      float* p = img.px(x, y);
      p[0] = float(x) / w;
      p[1] = t;
      p[2] = float(y) / h;
      p[3] = 1.0f;
    }
  }
  return img;
}

TEST(MovieStream, EncodesEveryFrameAndRenamesAtTheEnd) {
  const fs::path dir = fs::temp_directory_path() / ("relcam_movie_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const fs::path mp4 = dir / "m.mp4";
  {
    auto m = MovieStream::open(mp4, 65, 47, 24.0);  // odd sizes: padded to even
    ASSERT_TRUE(m.has_value()) << m.error().describe();
    for (int k = 0; k < 7; ++k) ASSERT_TRUE(m->write(gradient(65, 47, k / 7.0f), {}));
    EXPECT_FALSE(fs::exists(mp4));  // only a temporary until finish()
    EXPECT_FALSE(m->write(gradient(64, 47, 0.0f), {}).has_value());  // the size is fixed
    ASSERT_TRUE(m->finish());
  }
  ASSERT_TRUE(fs::exists(mp4));
  const fs::path count = dir / "count.txt";
  auto rc = runProgram({"sh", "-c",
                        "ffprobe -v error -count_frames -select_streams v:0 -show_entries "
                        "stream=nb_read_frames -of csv=p=0 '" +
                            mp4.string() + "' > '" + count.string() + "'"});
  ASSERT_TRUE(rc.has_value());
  ASSERT_EQ(*rc, 0);
  std::ifstream in(count);
  int frames = 0;
  in >> frames;
  EXPECT_EQ(frames, 7);
  fs::remove_all(dir);
}

TEST(MovieStream, AnAbandonedMovieLeavesNothing) {
  const fs::path dir = fs::temp_directory_path() / ("relcam_movie_a_" + std::to_string(getpid()));
  fs::create_directories(dir);
  {
    auto m = MovieStream::open(dir / "never.mp4", 32, 32, 30.0);
    ASSERT_TRUE(m.has_value());
    ASSERT_TRUE(m->write(gradient(32, 32, 0.5f), {}));
  }  // destroyed without finish(): an interrupted render
  EXPECT_TRUE(fs::is_empty(dir)) << "temporary or partial movie left behind";
  fs::remove_all(dir);
}

}  // namespace
}  // namespace relcam::render
