// The EGL device backend (docs/egl.md): the platform rule on made-up device lists, then, where
// libEGL offers Mesa's software device (llvmpipe; Mesa 22.3 on Debian 12 does), a context on it,
// the same frames through EGL and OSMesa, the automatic choice on a machine without a GPU, and
// the failure paths.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <thread>
#include <vector>

#include "relcam/render/pipeline.h"

namespace relcam::render {
namespace {

using physics::MetricKind;

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

EglDevice device(int index, bool software, std::string node = "") {
  EglDevice d;
  d.index = index;
  d.software = software;
  d.extensions = software ? "EGL_MESA_device_software EGL_EXT_device_drm_render_node"
                          : "EGL_EXT_device_drm EGL_EXT_device_drm_render_node";
  d.drm_node = std::move(node);
  return d;
}

// ---- The rule, without EGL.

TEST(GlPlatformRule, ParsesAndNamesPlatforms) {
  for (GlPlatform p : {GlPlatform::kAuto, GlPlatform::kOsMesa, GlPlatform::kEgl}) {
    auto parsed = parseGlPlatform(glPlatformName(p));
    ASSERT_TRUE(parsed.has_value());
    EXPECT_EQ(*parsed, p);
  }
  auto bad = parseGlPlatform("glx");
  ASSERT_FALSE(bad.has_value());
  EXPECT_TRUE(contains(bad.error().message, "auto, osmesa or egl")) << bad.error().message;
}

TEST(GlPlatformRule, AutoWithoutEglPicksOsMesaAndSaysWhy) {
  const Expected<std::vector<EglDevice>> none =
      fail(ErrorCode::kUnsupported, "libEGL lacks the client extension EGL_EXT_platform_device");
  const GlPlatformChoice c = chooseGlPlatform(GlPlatform::kAuto, none);
  EXPECT_EQ(c.platform, GlPlatform::kOsMesa);
  EXPECT_TRUE(contains(c.reason, "EGL_EXT_platform_device")) << c.reason;
  EXPECT_TRUE(contains(c.describe(), "osmesa (auto: ")) << c.describe();
}

TEST(GlPlatformRule, AutoWithOnlySoftwareDevicePicksOsMesa) {
  const GlPlatformChoice c =
      chooseGlPlatform(GlPlatform::kAuto, std::vector<EglDevice>{device(0, true)});
  EXPECT_EQ(c.platform, GlPlatform::kOsMesa);
  EXPECT_TRUE(contains(c.reason, "no hardware EGL device")) << c.reason;
  EXPECT_TRUE(contains(c.reason, "EGL device 0 (Mesa software)")) << c.reason;
}

TEST(GlPlatformRule, AutoPrefersTheFirstHardwareDevice) {
  const std::vector<EglDevice> devs = {device(0, true), device(1, false, "/dev/dri/renderD128"),
                                       device(2, false, "/dev/dri/renderD129")};
  const GlPlatformChoice c = chooseGlPlatform(GlPlatform::kAuto, devs);
  EXPECT_EQ(c.platform, GlPlatform::kEgl);
  EXPECT_EQ(c.egl.device, 1);
  EXPECT_FALSE(c.egl.allow_software);
  EXPECT_TRUE(contains(c.reason, "EGL device 1 (hardware, /dev/dri/renderD128) is a GPU"))
      << c.reason;
  // An index under auto: that device when it is a GPU, OSMesa when it is the software one.
  EXPECT_EQ(chooseGlPlatform(GlPlatform::kAuto, devs, 2).egl.device, 2);
  const GlPlatformChoice sw = chooseGlPlatform(GlPlatform::kAuto, devs, 0);
  EXPECT_EQ(sw.platform, GlPlatform::kOsMesa);
  EXPECT_TRUE(contains(sw.reason, "software")) << sw.reason;
  const GlPlatformChoice out = chooseGlPlatform(GlPlatform::kAuto, devs, 7);
  EXPECT_EQ(out.platform, GlPlatform::kOsMesa);
  EXPECT_TRUE(contains(out.reason, "out of range")) << out.reason;
}

TEST(GlPlatformRule, ForcedPlatformsAreKept) {
  const Expected<std::vector<EglDevice>> none = fail(ErrorCode::kUnsupported, "no libEGL");
  const GlPlatformChoice egl = chooseGlPlatform(GlPlatform::kEgl, none);
  EXPECT_EQ(egl.platform, GlPlatform::kEgl);
  EXPECT_TRUE(egl.egl.allow_software);
  EXPECT_EQ(egl.egl.device, -1);
  EXPECT_EQ(chooseGlPlatform(GlPlatform::kEgl, none, 3).egl.device, 3);
  const std::vector<EglDevice> gpu = {device(0, false)};
  EXPECT_EQ(chooseGlPlatform(GlPlatform::kOsMesa, gpu).platform, GlPlatform::kOsMesa);
}

TEST(GlPlatformRule, PickEglDevice) {
  const std::vector<EglDevice> sw = {device(0, true)};
  auto strict = pickEglDevice(sw, {});
  ASSERT_FALSE(strict.has_value());
  EXPECT_TRUE(contains(strict.error().message, "no hardware EGL device")) << strict.error().message;
  EXPECT_EQ(pickEglDevice(sw, {.device = -1, .allow_software = true}).value_or(-1), 0);
  EXPECT_EQ(pickEglDevice(sw, {.device = 0, .allow_software = false}).value_or(-1), 0);
  auto range = pickEglDevice(sw, {.device = 1, .allow_software = true});
  ASSERT_FALSE(range.has_value());
  EXPECT_EQ(range.error().code, ErrorCode::kInvalidArgument);
  EXPECT_TRUE(contains(range.error().message, "EGL device 1 is out of range: 1 device(s)"))
      << range.error().message;
  EXPECT_FALSE(pickEglDevice({}, {.device = -1, .allow_software = true}).has_value());
  const std::vector<EglDevice> mixed = {device(0, true), device(1, false)};
  EXPECT_EQ(pickEglDevice(mixed, {}).value_or(-1), 1);
}

// ---- On this machine's libEGL.

/// Mesa's software device, or why there is none (the EGL tests then skip with that reason).
struct SoftwareDevice {
  int index = -1;
  bool gpu_present = false;
  std::string why_not;
};

const SoftwareDevice& softwareDevice() {
  static const SoftwareDevice d = [] {
    SoftwareDevice s;
    auto devs = listEglDevices();
    if (!devs) {
      s.why_not = "no EGL device list: " + devs.error().message;
      return s;
    }
    for (const EglDevice& e : *devs) {
      if (e.software && s.index < 0) s.index = e.index;
      if (!e.software) s.gpu_present = true;
    }
    if (s.index < 0) {
      s.why_not = "libEGL lists no Mesa software device (EGL_MESA_device_software)";
      return s;
    }
    // A device listed is not yet a context that works: try one.
    auto ctx = createEglContext({.device = s.index, .allow_software = true});
    if (!ctx) {
      s.why_not =
          "Mesa's software EGL device gives no OpenGL 4.5 core context: " + ctx.error().message;
      s.index = -1;
    }
    return s;
  }();
  return d;
}

#define REQUIRE_SOFTWARE_EGL()                                                \
  do {                                                                        \
    if (softwareDevice().index < 0) GTEST_SKIP() << softwareDevice().why_not; \
  } while (0)

TEST(GlEgl, ListsDevicesWithTheirKind) {
  auto devs = listEglDevices();
  if (!devs) GTEST_SKIP() << devs.error().message;
  ASSERT_FALSE(devs->empty());
  for (std::size_t i = 0; i < devs->size(); ++i) {
    const EglDevice& d = (*devs)[i];
    EXPECT_EQ(d.index, int(i));
    EXPECT_EQ(d.software, contains(d.extensions, "EGL_MESA_device_software"));
    EXPECT_TRUE(contains(d.describe(), "EGL device " + std::to_string(i))) << d.describe();
  }
}

TEST(GlEgl, CreatesAContextOnTheSoftwareDevice) {
  REQUIRE_SOFTWARE_EGL();
  auto ctx = createEglContext({.device = softwareDevice().index, .allow_software = true});
  ASSERT_TRUE(ctx.has_value()) << ctx.error().describe();
  const std::string d = (*ctx)->describe();
  EXPECT_TRUE(contains(d, "llvmpipe")) << d;
  EXPECT_TRUE(contains(d, "4.5")) << d;
  EXPECT_TRUE(contains(d, "(Mesa software) of ")) << d;
  EXPECT_TRUE(contains(d, "surfaceless") || contains(d, "pbuffer")) << d;
  auto gl = GlRenderer::create();  // the shaders compile in it
  ASSERT_TRUE(gl.has_value()) << gl.error().describe();
}

TEST(GlEgl, ForcedEglTakesTheSoftwareDeviceWithoutAGpu) {
  REQUIRE_SOFTWARE_EGL();
  if (softwareDevice().gpu_present) GTEST_SKIP() << "this machine has a GPU EGL device";
  GlPlatformChoice choice;
  auto ctx = createGlContext(GlPlatform::kEgl, {}, &choice);
  ASSERT_TRUE(ctx.has_value()) << ctx.error().describe();
  EXPECT_EQ(choice.platform, GlPlatform::kEgl);
  EXPECT_TRUE(contains((*ctx)->describe(), "Mesa software")) << (*ctx)->describe();
}

TEST(GlEgl, AutoOnAMachineWithoutAGpuPicksOsMesaAndSaysWhy) {
  auto devs = listEglDevices();
  if (devs && std::any_of(devs->begin(), devs->end(), [](auto& d) { return !d.software; })) {
    GTEST_SKIP() << "this machine has a GPU EGL device: auto takes EGL here";
  }
  GlPlatformChoice choice;
  auto ctx = createGlContext(GlPlatform::kAuto, {}, &choice);
  ASSERT_TRUE(ctx.has_value()) << ctx.error().describe();
  EXPECT_EQ(choice.requested, GlPlatform::kAuto);
  EXPECT_EQ(choice.platform, GlPlatform::kOsMesa);
  EXPECT_TRUE(contains(choice.reason, devs ? "no hardware EGL device" : "no EGL device platform"))
      << choice.reason;
  EXPECT_FALSE(contains((*ctx)->describe(), "EGL")) << (*ctx)->describe();
  // The renderer's default is auto, and reports it.
  auto pano = loadPanoramaSource("grid:256");
  ASSERT_TRUE(pano.has_value());
  auto fr = FrameRenderer::create(std::move(*pano), {});
  ASSERT_TRUE(fr.has_value()) << fr.error().describe();
  EXPECT_EQ((*fr)->glPlatform().platform, GlPlatform::kOsMesa);
  EXPECT_TRUE(contains((*fr)->glPlatform().describe(), "osmesa (auto: "))
      << (*fr)->glPlatform().describe();
}

TEST(GlEgl, FailuresAreErrorsThatSayWhy) {
  REQUIRE_SOFTWARE_EGL();
  auto range = createEglContext({.device = 99, .allow_software = true});
  ASSERT_FALSE(range.has_value());
  EXPECT_TRUE(contains(range.error().message, "EGL device 99 is out of range"))
      << range.error().message;
  // The same through the platform selector and the renderer: no fallback when EGL is forced.
  GlContextOptions o;
  o.egl_device = 99;
  auto forced = createGlContext(GlPlatform::kEgl, o);
  ASSERT_FALSE(forced.has_value());
  EXPECT_TRUE(contains(forced.error().message, "out of range")) << forced.error().message;
  EXPECT_TRUE(contains(forced.error().message, "--gl-platform egl")) << forced.error().message;
  // An EGL context is current on one thread at a time: asking for it on another is an error.
  auto ctx = createEglContext({.device = softwareDevice().index, .allow_software = true});
  ASSERT_TRUE(ctx.has_value()) << ctx.error().describe();
  Expected<void> elsewhere;
  std::thread([&] { elsewhere = (*ctx)->makeCurrent(); }).join();
  ASSERT_FALSE(elsewhere.has_value());
  EXPECT_TRUE(contains(elsewhere.error().message, "EGL_BAD_ACCESS")) << elsewhere.error().message;
  EXPECT_TRUE((*ctx)->makeCurrent().has_value());
  if (!softwareDevice().gpu_present) {
    auto strict = createEglContext({.device = -1, .allow_software = false});
    ASSERT_FALSE(strict.has_value());
    EXPECT_TRUE(contains(strict.error().message, "no hardware EGL device"))
        << strict.error().message;
  }
}

FrameRenderer::Frame frame(int which) {
  FrameRenderer::Frame f;
  auto& c = f.settings.camera;
  c.width = 160;
  c.height = 90;
  c.fov_deg = 90.0;
  f.budget_px = 0.5;
  if (which == 0) {  // lensed, across the photon ring
    f.view.metric.kind = MetricKind::kSchwarzschild;
    f.view.metric.r_obs = 4.0;
    c.yaw = degToRad(100.0);
    f.settings.filter.filter = Filter::kTrilinear;
  } else {  // a boost in flat space, with the colour shift
    f.view.metric.kind = MetricKind::kMinkowski;
    f.view.boost = Boost{0.7, directionFromYawPitch(degToRad(30.0), degToRad(10.0))};
    f.settings.doppler = true;
  }
  return f;
}

double maxAbsDiff(const Image& a, const Image& b) {
  double m = 0.0;
  for (std::size_t i = 0; i < a.rgba.size(); ++i) {
    m = std::max(m, double(std::abs(a.rgba[i] - b.rgba[i])));
  }
  return m;
}

TEST(GlEgl, RendersTheSameFramesAsOsMesa) {
  REQUIRE_SOFTWARE_EGL();
  // Two panoramas on each platform, used in turn: a frame that went to another context (the
  // other library's, or the other renderer's) would show the other panorama.
  auto grid = loadPanoramaSource("grid:1024");
  auto dirs = loadPanoramaSource("directions");
  ASSERT_TRUE(grid.has_value() && dirs.has_value());
  FrameRenderer::Options eo;
  eo.gl_platform = GlPlatform::kEgl;
  eo.egl_device = softwareDevice().index;
  FrameRenderer::Options oo;
  oo.gl_platform = GlPlatform::kOsMesa;
  struct Pair {
    std::unique_ptr<FrameRenderer> egl, osmesa;
  };
  std::vector<Pair> pairs;
  for (const PanoramaSource* p : {&*grid, &*dirs}) {
    auto e = FrameRenderer::create(*p, eo);
    ASSERT_TRUE(e.has_value()) << e.error().describe();
    auto o = FrameRenderer::create(*p, oo);
    ASSERT_TRUE(o.has_value()) << o.error().describe();
    EXPECT_EQ((*e)->glPlatform().platform, GlPlatform::kEgl);
    EXPECT_EQ((*o)->glPlatform().platform, GlPlatform::kOsMesa);
    pairs.push_back({std::move(*e), std::move(*o)});
  }
  const std::string eb = pairs[0].egl->describeBackend(), ob = pairs[0].osmesa->describeBackend();
  EXPECT_TRUE(contains(eb, "EGL device")) << eb;
  EXPECT_FALSE(contains(ob, "EGL")) << ob;
  // One llvmpipe behind both: the same bits. Otherwise within float rounding.
  const double tol = contains(eb, "llvmpipe") && contains(ob, "llvmpipe") ? 0.0 : 1e-3;
  for (int pass = 0; pass < 2; ++pass) {
    for (int which = 0; which < 2; ++which) {
      SCOPED_TRACE(::testing::Message() << "frame " << which << ", pass " << pass);
      const FrameRenderer::Frame f = frame(which);
      std::vector<Image> e, o;
      for (Pair& p : pairs) {
        auto a = p.egl->render(f);
        ASSERT_TRUE(a.has_value()) << a.error().describe();
        auto b = p.osmesa->render(f);
        ASSERT_TRUE(b.has_value()) << b.error().describe();
        ASSERT_EQ(a->width, b->width);
        ASSERT_EQ(a->height, b->height);
        EXPECT_EQ(countNonFinite(*a), 0u);
        e.push_back(std::move(*a));
        o.push_back(std::move(*b));
      }
      for (std::size_t k = 0; k < pairs.size(); ++k) {
        double sum = 0.0;
        for (float v : o[k].rgba) sum += std::abs(double(v));
        EXPECT_GT(sum, 0.01 * double(o[k].rgba.size())) << "panorama " << k << ": black frame";
        EXPECT_LE(maxAbsDiff(e[k], o[k]), tol) << "panorama " << k;
      }
      EXPECT_GT(maxAbsDiff(e[0], e[1]), 0.1) << "the two panoramas render differently";
    }
  }
}

}  // namespace
}  // namespace relcam::render
