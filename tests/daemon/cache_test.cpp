// relcamd's cache pruning (daemon/cache.h): least recently used whole entries go first, only the
// caches' own file names are touched, and relcamd.yaml's cache_max_mb.
#include "relcam/daemon/cache.h"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>

#include "relcam/daemon/config.h"
#include "support/temp_dir.h"

namespace fs = std::filesystem;
using namespace relcam::daemon;

namespace {

class CacheTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = relcam::testing_support::testTempDir("relcam-cache-test");
    fs::create_directories(dir_ / "tables");
    fs::create_directories(dir_ / "panoramas");
  }
  /// A file of `bytes` bytes last used `age_s` seconds ago.
  fs::path put(const std::string& rel, std::size_t bytes, int age_s) {
    const fs::path p = dir_ / rel;
    std::ofstream(p, std::ios::binary) << std::string(bytes, 'x');
    fs::last_write_time(p, fs::file_time_type::clock::now() - std::chrono::seconds(age_s));
    return p;
  }
  fs::path dir_;
};

const std::string kTableA = "00000000000000aa", kTableB = "00000000000000bb",
                  kTableC = "00000000000000cc";
const std::string kPanoOld(64, '1'), kPanoNew(64, '2');

TEST_F(CacheTest, PruningRemovesLeastRecentlyUsedWholeEntriesDownToTheBudget) {
  put("tables/" + kTableA + ".lut", 1000, 300);
  put("panoramas/" + kPanoOld + ".exr", 3000, 200);
  put("panoramas/" + kPanoOld + ".json", 100, 200);
  put("tables/" + kTableB + ".lut", 1000, 100);
  put("tables/" + kTableC + ".lut", 1000, 50);
  put("panoramas/" + kPanoNew + ".exr", 3000, 10);
  put("panoramas/" + kPanoNew + ".json", 100, 10);
  // Not the caches' own names: never counted, never removed, however old or large.
  const fs::path foreign[] = {
      put("tables/notes.txt", 100000, 9000),
      put("tables/00000000000000AA.lut", 100000, 9000),  // upper case: not a cache name
      put("panoramas/." + kPanoOld + ".exr.tmp-0badf00d", 50000, 9000),
      put("panoramas/" + kPanoOld + ".png", 50000, 9000),
  };
  fs::create_directory(dir_ / "panoramas" / (std::string(64, '3') + ".exr"));  // a directory

  // 9200 bytes in 5 entries; down to 5000: A (1000), the old panorama (3100), B (1000).
  const CachePruneResult r = pruneCache(dir_, 5000);
  EXPECT_TRUE(r.errors.empty());
  EXPECT_EQ(r.entries_removed, 3u);
  EXPECT_EQ(r.bytes_removed, 5100u);
  EXPECT_EQ(r.bytes_kept, 4100u);
  EXPECT_FALSE(fs::exists(dir_ / "tables" / (kTableA + ".lut")));
  EXPECT_FALSE(fs::exists(dir_ / "panoramas" / (kPanoOld + ".exr")));
  EXPECT_FALSE(fs::exists(dir_ / "panoramas" / (kPanoOld + ".json")));
  EXPECT_FALSE(fs::exists(dir_ / "tables" / (kTableB + ".lut")));
  EXPECT_TRUE(fs::exists(dir_ / "tables" / (kTableC + ".lut")));
  EXPECT_TRUE(fs::exists(dir_ / "panoramas" / (kPanoNew + ".exr")));
  EXPECT_TRUE(fs::exists(dir_ / "panoramas" / (kPanoNew + ".json")));
  for (const fs::path& f : foreign) EXPECT_TRUE(fs::exists(f)) << f;

  // Within the budget: nothing more goes.
  const CachePruneResult again = pruneCache(dir_, 5000);
  EXPECT_EQ(again.entries_removed, 0u);
  EXPECT_EQ(again.bytes_kept, 4100u);
}

TEST_F(CacheTest, APanoramaIsOneEntryAgedByItsNewestFile) {
  // The record was touched by a hit just now, the image long ago: the pair is recent, and the
  // older table goes first.
  put("panoramas/" + kPanoOld + ".exr", 3000, 5000);
  put("panoramas/" + kPanoOld + ".json", 100, 1);
  put("tables/" + kTableA + ".lut", 1000, 100);
  const CachePruneResult r = pruneCache(dir_, 3500);
  EXPECT_EQ(r.entries_removed, 1u);
  EXPECT_FALSE(fs::exists(dir_ / "tables" / (kTableA + ".lut")));
  EXPECT_TRUE(fs::exists(dir_ / "panoramas" / (kPanoOld + ".exr")));
  // A budget smaller than the entry: the whole pair goes, never half of it.
  const CachePruneResult all = pruneCache(dir_, 1000);
  EXPECT_EQ(all.entries_removed, 1u);
  EXPECT_EQ(all.bytes_kept, 0u);
  EXPECT_FALSE(fs::exists(dir_ / "panoramas" / (kPanoOld + ".json")));
}

TEST_F(CacheTest, AMissingCacheIsEmptyAndATouchMarksAUse) {
  const CachePruneResult r = pruneCache(dir_ / "nowhere", 0);
  EXPECT_EQ(r.entries_removed, 0u);
  EXPECT_EQ(r.bytes_kept, 0u);
  EXPECT_TRUE(r.errors.empty());
  const fs::path f = put("tables/" + kTableA + ".lut", 10, 3600);
  const auto before = fs::last_write_time(f);
  touchCacheFile(f);
  EXPECT_GT(fs::last_write_time(f), before + std::chrono::seconds(3000));
  touchCacheFile(dir_ / "tables/missing.lut");  // ignored
  EXPECT_FALSE(fs::exists(dir_ / "tables/missing.lut"));
}

TEST_F(CacheTest, CacheMaxMbInRelcamdYaml) {
  EXPECT_EQ(DaemonConfig::defaults().cache_max_bytes, std::uintmax_t(10240) << 20);
  const fs::path cfg = dir_ / "relcamd.yaml";
  std::ofstream(cfg) << "state_dir: state\ncache_max_mb: 5\n";
  auto c = loadDaemonConfig(cfg);
  ASSERT_TRUE(c) << c.error().describe();
  EXPECT_EQ(c->cache_max_bytes, std::uintmax_t(5) << 20);
  std::ofstream(cfg) << "state_dir: state\ncache_max_mb: 0\n";
  c = loadDaemonConfig(cfg);
  ASSERT_TRUE(c) << c.error().describe();
  EXPECT_EQ(c->cache_max_bytes, 0u);
  std::ofstream(cfg) << "state_dir: state\n\ncache_max_mb: -3\n";
  c = loadDaemonConfig(cfg);
  ASSERT_FALSE(c);
  EXPECT_NE(c.error().describe().find("relcamd.yaml:3:"), std::string::npos)
      << c.error().describe();
  EXPECT_NE(c.error().describe().find("cache_max_mb"), std::string::npos) << c.error().describe();
}

}  // namespace
