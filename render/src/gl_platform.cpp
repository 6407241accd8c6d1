// Which headless OpenGL context a frame renders in: OSMesa, or EGL on a device (docs/egl.md).
// The rule is apart from EGL itself, so that it is testable with any list of devices.
#include <fmt/format.h>

#include <string>
#include <vector>

#include "relcam/render/gl_backend.h"

namespace relcam::render {

std::string EglDevice::describe() const {
  if (software) return fmt::format("EGL device {} (Mesa software)", index);
  if (drm_node.empty()) return fmt::format("EGL device {} (hardware)", index);
  return fmt::format("EGL device {} (hardware, {})", index, drm_node);
}

Expected<int> pickEglDevice(const std::vector<EglDevice>& devices, const EglOptions& options) {
  auto list = [&] {
    std::string s;
    for (const EglDevice& d : devices) s += (s.empty() ? "" : ", ") + d.describe();
    return s.empty() ? std::string("none") : s;
  };
  if (options.device >= 0) {
    if (options.device >= int(devices.size())) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("EGL device {} is out of range: {} device(s): {}", options.device,
                              devices.size(), list()));
    }
    return options.device;
  }
  for (const EglDevice& d : devices) {
    if (!d.software) return d.index;
  }
  if (devices.empty()) return fail(ErrorCode::kUnsupported, "no EGL device");
  if (!options.allow_software) {
    return fail(ErrorCode::kUnsupported,
                fmt::format("no hardware EGL device, only Mesa's software device ({}); it is "
                            "used only when asked for (--gl-platform egl)",
                            list()));
  }
  return devices.front().index;
}

Expected<GlPlatform> parseGlPlatform(std::string_view name) {
  if (name == "auto") return GlPlatform::kAuto;
  if (name == "osmesa") return GlPlatform::kOsMesa;
  if (name == "egl") return GlPlatform::kEgl;
  return fail(ErrorCode::kInvalidArgument,
              fmt::format("--gl-platform '{}': auto, osmesa or egl", name));
}

std::string_view glPlatformName(GlPlatform platform) {
  switch (platform) {
    case GlPlatform::kAuto: return "auto";
    case GlPlatform::kOsMesa: return "osmesa";
    case GlPlatform::kEgl: return "egl";
  }
  return "?";
}

std::string GlPlatformChoice::describe() const {
  return fmt::format("{} ({}: {})", glPlatformName(platform), glPlatformName(requested), reason);
}

GlPlatformChoice chooseGlPlatform(GlPlatform requested,
                                  const Expected<std::vector<EglDevice>>& devices, int egl_device) {
  GlPlatformChoice c;
  c.requested = requested;
  c.egl.device = egl_device;
  switch (requested) {
    case GlPlatform::kOsMesa:
      c.platform = GlPlatform::kOsMesa;
      c.reason = "asked for";
      return c;
    case GlPlatform::kEgl:
      c.platform = GlPlatform::kEgl;
      c.egl.allow_software = true;
      c.reason = egl_device >= 0 ? fmt::format("asked for, EGL device {}", egl_device)
                                 : "asked for (a GPU device if any, else Mesa's software device)";
      return c;
    case GlPlatform::kAuto: break;
  }
  c.platform = GlPlatform::kOsMesa;
  if (!devices) {
    c.reason = "no EGL device platform: " + devices.error().message;
    return c;
  }
  EglOptions o;
  o.device = egl_device;
  o.allow_software = false;
  auto picked = pickEglDevice(*devices, o);
  if (!picked) {
    c.reason = picked.error().message;
    return c;
  }
  const EglDevice& d = (*devices)[std::size_t(*picked)];
  if (d.software) {
    c.reason = fmt::format(
        "{} is Mesa's software device, not a GPU; auto uses it only as "
        "--gl-platform egl",
        d.describe());
    return c;
  }
  c.platform = GlPlatform::kEgl;
  c.egl = o;
  c.egl.device = *picked;
  c.reason = fmt::format("{} is a GPU", d.describe());
  return c;
}

Expected<std::unique_ptr<GlContext>> createGlContext(GlPlatform platform,
                                                     const GlContextOptions& options,
                                                     GlPlatformChoice* choice) {
  // OSMesa alone needs no EGL: its choice does not load the EGL vendor libraries.
  GlPlatformChoice c = platform == GlPlatform::kOsMesa
                           ? chooseGlPlatform(platform, fail(ErrorCode::kUnsupported, "not asked"),
                                              options.egl_device)
                           : chooseGlPlatform(platform, listEglDevices(), options.egl_device);
  Expected<std::unique_ptr<GlContext>> ctx;
  if (c.platform == GlPlatform::kEgl) {
    ctx = createEglContext(c.egl, options.rasterizer_threads);
    if (!ctx && platform == GlPlatform::kAuto) {
      c.platform = GlPlatform::kOsMesa;
      c.reason += fmt::format(", but it failed ({}); falling back to OSMesa", ctx.error().message);
    }
  }
  if (c.platform == GlPlatform::kOsMesa) ctx = createOsMesaContext(options.rasterizer_threads);
  if (choice) *choice = c;
  if (!ctx) {
    return fail(ctx.error().code, fmt::format("{} (--gl-platform {}: {})", ctx.error().message,
                                              glPlatformName(platform), c.reason));
  }
  return ctx;
}

}  // namespace relcam::render
