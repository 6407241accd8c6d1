// SphereMask: cell conventions, dilation on the sphere (poles, seam) checked against brute-force
// distances, union, solid-angle coverage, serialisation round trip and corrupt input.
#include "relcam/common/sphere_mask.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

namespace relcam {
namespace {

constexpr double kPi = std::numbers::pi;

std::vector<Vec3> randomDirections(int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  std::vector<Vec3> out;
  for (int i = 0; i < n; ++i) out.push_back(Vec3(g(rng), g(rng), g(rng)).normalized());
  return out;
}

/// Directions within angle r of `c` (uniform in the cap), including its rim.
std::vector<Vec3> capDirections(const Vec3& c, double r, int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const Vec3 t1 = anyPerpendicular(c), t2 = c.cross(t1);
  std::vector<Vec3> out;
  for (int i = 0; i < n; ++i) {
    const double cr = 1.0 - u(rng) * (1.0 - std::cos(r));
    const double th = i % 8 == 0 ? r * (1 - 1e-12) : std::acos(cr);
    const double ph = 2 * kPi * u(rng);
    out.push_back(std::cos(th) * c + std::sin(th) * (std::cos(ph) * t1 + std::sin(ph) * t2));
  }
  return out;
}

TEST(SphereMask, CellsFollowTheEquirectConventions) {
  auto m = SphereMask::make(360);
  ASSERT_TRUE(m);
  EXPECT_EQ(m->height(), 180);
  // Forward (yaw 0) is just right of the centre column boundary; the zenith is row 0; yaw +90
  // (the viewer's right) is at three quarters of the width.
  EXPECT_EQ(m->cellOf(Vec3::UnitX()), std::make_pair(180, 90));
  EXPECT_EQ(m->cellOf(Vec3::UnitZ()).second, 0);
  EXPECT_EQ(m->cellOf(-Vec3::UnitZ()).second, 179);
  EXPECT_EQ(m->cellOf(directionFromYawPitch(degToRad(90.5), 0.3)).first, 270);
  EXPECT_EQ(m->cellOf(directionFromYawPitch(degToRad(-179.5), 0.0)).first, 0);
  for (const Vec3& d : randomDirections(2000, 3)) {
    const auto [i, j] = m->cellOf(d);
    EXPECT_LE(angleBetween(d, m->cellCentre(i, j)), m->cellRadius(j)) << i << " " << j;
  }
  m->set(Vec3::UnitX());
  EXPECT_TRUE(m->test(directionFromYawPitch(degToRad(0.9), degToRad(-0.9))));
  EXPECT_FALSE(m->test(directionFromYawPitch(degToRad(-0.1), 0.0)));
  EXPECT_EQ(m->count(), 1u);
  EXPECT_FALSE(SphereMask::make(7));
  EXPECT_FALSE(SphereMask::make(2));
}

TEST(SphereMask, DilationCoversEveryDirectionWithinTheRadius) {
  // Seeds at the zenith, the nadir, on the seam and near a pole across the seam.
  const std::vector<Vec3> seeds = {Vec3::UnitZ(), -Vec3::UnitZ(),
                                   directionFromYawPitch(kPi, degToRad(20)),
                                   directionFromYawPitch(degToRad(179.9), degToRad(85)),
                                   directionFromYawPitch(degToRad(-40), degToRad(-60))};
  for (double r_deg : {0.3, 2.0, 15.0, 100.0}) {
    auto m = SphereMask::make(720);
    ASSERT_TRUE(m);
    for (const Vec3& s : seeds) m->set(s);
    const SphereMask seeded = *m;
    m->dilate(degToRad(r_deg));
    int misses = 0;
    for (std::size_t k = 0; k < seeds.size(); ++k) {
      // Every direction within r of any point of a seed's cell.
      const auto [i, j] = seeded.cellOf(seeds[k]);
      const Vec3 c = seeded.cellCentre(i, j);
      for (const Vec3& d :
           capDirections(c, degToRad(r_deg) + seeded.cellRadius(j) * 0.999, 3000, 17 + k)) {
        // Only directions truly within r of the cell are required (the cap above overshoots
        // corners): test against the seed itself with r.
        if (angleBetween(d, seeds[k]) <= degToRad(r_deg)) misses += m->test(d) ? 0 : 1;
      }
    }
    EXPECT_EQ(misses, 0) << r_deg;
    // And not much more: nothing farther than r + two cell diagonals from every seed.
    int far_marked = 0;
    for (const Vec3& d : randomDirections(20000, 5)) {
      double nearest = kPi;
      for (const Vec3& s : seeds) nearest = std::min(nearest, angleBetween(d, s));
      if (nearest > degToRad(r_deg) + 4 * seeded.cellAngle() && m->test(d)) ++far_marked;
    }
    EXPECT_EQ(far_marked, 0) << r_deg;
  }
}

TEST(SphereMask, CapMatchesDilationOfItsCentre) {
  auto a = SphereMask::make(360), b = SphereMask::make(360);
  ASSERT_TRUE(a && b);
  const Vec3 c = directionFromYawPitch(degToRad(-179.7), degToRad(-88.9));
  a->addCap(c, degToRad(7));
  for (const Vec3& d : capDirections(c, degToRad(7), 5000, 9)) EXPECT_TRUE(a->test(d));
  b->set(c);
  b->dilate(degToRad(7));
  // The cap marks cells near the cap; dilating the centre's cell adds that cell's extent.
  EXPECT_LE(a->count(), b->count());
  EXPECT_GT(a->count(), b->count() / 2);
}

TEST(SphereMask, CoverageIsSolidAngleWeighted) {
  auto m = SphereMask::make(256);
  ASSERT_TRUE(m);
  EXPECT_EQ(m->coverage(), 0.0);
  // The northern hemisphere: half the sphere though its rows near the pole are many cells.
  for (int j = 0; j < m->height() / 2; ++j) {
    for (int i = 0; i < m->width(); ++i) m->setCell(i, j);
  }
  EXPECT_NEAR(m->coverage(), 0.5, 1e-12);
  // A polar cap of 30 deg: 2 pi (1 - cos 30) / 4 pi, up to the cells along its rim.
  auto cap = SphereMask::make(1440);
  ASSERT_TRUE(cap);
  cap->addCap(Vec3::UnitZ(), degToRad(30));
  EXPECT_NEAR(cap->coverage(), (1 - std::cos(degToRad(30))) / 2, 0.004);
  m->fill(true);
  EXPECT_NEAR(m->coverage(), 1.0, 1e-12);
}

TEST(SphereMask, UnionAndCoarsening) {
  auto a = SphereMask::make(64), b = SphereMask::make(64), c = SphereMask::make(32);
  ASSERT_TRUE(a && b && c);
  a->set(Vec3::UnitX());
  b->set(-Vec3::UnitY());
  ASSERT_TRUE(a->unite(*b));
  EXPECT_TRUE(a->test(Vec3::UnitX()) && a->test(-Vec3::UnitY()));
  EXPECT_EQ(a->count(), 2u);
  EXPECT_FALSE(a->unite(*c));
  auto coarse = a->coarsened(4);
  ASSERT_TRUE(coarse);
  EXPECT_EQ(coarse->width(), 16);
  EXPECT_TRUE(coarse->test(Vec3::UnitX()) && coarse->test(-Vec3::UnitY()));
  EXPECT_EQ(coarse->count(), 2u);
  EXPECT_FALSE(a->coarsened(3));
}

TEST(SphereMask, JsonRoundTripIsCompactAndExact) {
  auto m = SphereMask::make(1440);
  ASSERT_TRUE(m);
  m->addCap(directionFromYawPitch(kPi, 0.2), degToRad(40));
  m->addCap(Vec3::UnitZ(), degToRad(3));
  const nlohmann::json j = m->toJson();
  const std::string text = j.dump();
  EXPECT_LT(text.size(), 20000u);  // 1 MB of cells as runs
  auto back = SphereMask::fromJson(nlohmann::json::parse(text));
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_TRUE(*back == *m);
  // Full and empty masks round-trip too.
  for (bool v : {false, true}) {
    auto f = SphereMask::make(16);
    ASSERT_TRUE(f);
    f->fill(v);
    auto g = SphereMask::fromJson(f->toJson());
    ASSERT_TRUE(g);
    EXPECT_TRUE(*g == *f);
  }
  // Corruption is detected.
  nlohmann::json bad = j;
  bad["height"] = 100;
  EXPECT_FALSE(SphereMask::fromJson(bad));
  bad = j;
  bad["data"] = "AAAA";
  EXPECT_FALSE(SphereMask::fromJson(bad));
  bad = j;
  bad["data"] = "not base64!";
  EXPECT_FALSE(SphereMask::fromJson(bad));
  bad = j;
  bad.erase("width");
  EXPECT_FALSE(SphereMask::fromJson(bad));
}

TEST(SphereMask, Base64MatchesRfc4648) {
  auto enc = [](std::string s) {
    return base64Encode(std::vector<std::uint8_t>(s.begin(), s.end()));
  };
  EXPECT_EQ(enc(""), "");
  EXPECT_EQ(enc("f"), "Zg==");
  EXPECT_EQ(enc("fo"), "Zm8=");
  EXPECT_EQ(enc("foo"), "Zm9v");
  EXPECT_EQ(enc("foobar"), "Zm9vYmFy");
  auto dec = base64Decode("Zm9vYg==");
  ASSERT_TRUE(dec);
  EXPECT_EQ(std::string(dec->begin(), dec->end()), "foob");
  EXPECT_FALSE(base64Decode("Zm9"));
}

}  // namespace
}  // namespace relcam
