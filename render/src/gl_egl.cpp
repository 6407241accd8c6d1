// EGL on the device platform (EGL_EXT_device_enumeration + EGL_EXT_platform_device): a headless
// OpenGL 4.5 core context on a GPU, or on Mesa's software device (llvmpipe), with no X server,
// no GBM and no window. The same GlRenderer runs on it (docs/egl.md).
#include <glad/gl.h>
//
#define EGL_NO_X11
#define MESA_EGL_NO_X11_HEADERS
#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <fmt/format.h>

#include <cstdlib>
#include <mutex>
#include <string>
#include <vector>

#include "gl_loader.h"
#include "relcam/render/gl_backend.h"

namespace relcam::render {
namespace {

std::string eglErrorName(EGLint e) {
  switch (e) {
    case EGL_SUCCESS: return "EGL_SUCCESS";
    case EGL_NOT_INITIALIZED: return "EGL_NOT_INITIALIZED";
    case EGL_BAD_ACCESS: return "EGL_BAD_ACCESS";
    case EGL_BAD_ALLOC: return "EGL_BAD_ALLOC";
    case EGL_BAD_ATTRIBUTE: return "EGL_BAD_ATTRIBUTE";
    case EGL_BAD_CONFIG: return "EGL_BAD_CONFIG";
    case EGL_BAD_CONTEXT: return "EGL_BAD_CONTEXT";
    case EGL_BAD_CURRENT_SURFACE: return "EGL_BAD_CURRENT_SURFACE";
    case EGL_BAD_DISPLAY: return "EGL_BAD_DISPLAY";
    case EGL_BAD_MATCH: return "EGL_BAD_MATCH";
    case EGL_BAD_NATIVE_PIXMAP: return "EGL_BAD_NATIVE_PIXMAP";
    case EGL_BAD_NATIVE_WINDOW: return "EGL_BAD_NATIVE_WINDOW";
    case EGL_BAD_PARAMETER: return "EGL_BAD_PARAMETER";
    case EGL_BAD_SURFACE: return "EGL_BAD_SURFACE";
    case EGL_CONTEXT_LOST: return "EGL_CONTEXT_LOST";
    default: return fmt::format("EGL error 0x{:04x}", e);
  }
}

std::string lastEglError() { return eglErrorName(eglGetError()); }

/// Whether the space-separated extension list `list` names `ext`.
bool hasExtension(const char* list, std::string_view ext) {
  if (list == nullptr) return false;
  std::string_view s(list);
  std::size_t pos = 0;
  while (pos < s.size()) {
    const std::size_t end = std::min(s.find(' ', pos), s.size());
    if (s.substr(pos, end - pos) == ext) return true;
    pos = end + 1;
  }
  return false;
}

void* eglProc(const char* name) { return reinterpret_cast<void*>(eglGetProcAddress(name)); }

void eglRelease() {
  const EGLDisplay d = eglGetCurrentDisplay();
  if (d != EGL_NO_DISPLAY) eglMakeCurrent(d, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
}

/// The device-platform entry points, looked up once (they are extensions, not in libEGL's ABI).
struct DeviceApi {
  PFNEGLQUERYDEVICESEXTPROC queryDevices = nullptr;
  PFNEGLQUERYDEVICESTRINGEXTPROC queryDeviceString = nullptr;
  PFNEGLGETPLATFORMDISPLAYEXTPROC getPlatformDisplay = nullptr;
};

Expected<DeviceApi> deviceApi() {
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  if (client == nullptr) {
    return fail(ErrorCode::kUnsupported,
                "libEGL has no client extensions (EGL_EXT_client_extensions), so no EGL device "
                "platform; is libegl1 with a vendor library (libegl-mesa0, NVIDIA's) installed?");
  }
  // EGL_EXT_device_base is the older name of enumeration + query together.
  const bool enumeration = hasExtension(client, "EGL_EXT_device_enumeration") ||
                           hasExtension(client, "EGL_EXT_device_base");
  const bool query =
      hasExtension(client, "EGL_EXT_device_query") || hasExtension(client, "EGL_EXT_device_base");
  for (auto [have, name] :
       {std::pair{enumeration, "EGL_EXT_device_enumeration"},
        std::pair{query, "EGL_EXT_device_query"},
        std::pair{hasExtension(client, "EGL_EXT_platform_base"), "EGL_EXT_platform_base"},
        std::pair{hasExtension(client, "EGL_EXT_platform_device"), "EGL_EXT_platform_device"}}) {
    if (!have) {
      return fail(
          ErrorCode::kUnsupported,
          fmt::format("libEGL lacks the client extension {} (it offers: {})", name, client));
    }
  }
  DeviceApi api;
  api.queryDevices =
      reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
  api.queryDeviceString = reinterpret_cast<PFNEGLQUERYDEVICESTRINGEXTPROC>(
      eglGetProcAddress("eglQueryDeviceStringEXT"));
  api.getPlatformDisplay = reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(
      eglGetProcAddress("eglGetPlatformDisplayEXT"));
  if (!api.queryDevices || !api.queryDeviceString || !api.getPlatformDisplay) {
    return fail(ErrorCode::kUnsupported,
                "libEGL advertises the device platform but eglGetProcAddress does not resolve "
                "eglQueryDevicesEXT / eglQueryDeviceStringEXT / eglGetPlatformDisplayEXT");
  }
  return api;
}

/// The raw device handles, in eglQueryDevicesEXT's order.
Expected<std::vector<EGLDeviceEXT>> queryDevices(const DeviceApi& api) {
  EGLint count = 0;
  if (!api.queryDevices(0, nullptr, &count)) {
    return fail(ErrorCode::kUnsupported,
                fmt::format("eglQueryDevicesEXT failed: {}", lastEglError()));
  }
  std::vector<EGLDeviceEXT> devices(std::size_t(std::max(count, 0)));
  if (count > 0 && !api.queryDevices(count, devices.data(), &count)) {
    return fail(ErrorCode::kUnsupported,
                fmt::format("eglQueryDevicesEXT failed: {}", lastEglError()));
  }
  devices.resize(std::size_t(std::max(count, 0)));
  if (devices.empty()) {
    return fail(ErrorCode::kUnsupported,
                "no EGL device: eglQueryDevicesEXT lists none (no GPU driver, and no Mesa "
                "software device; libegl-mesa0 provides one)");
  }
  return devices;
}

EglDevice deviceInfo(const DeviceApi& api, EGLDeviceEXT dev, int index) {
  EglDevice d;
  d.index = index;
  const char* ext = api.queryDeviceString(dev, EGL_EXTENSIONS);
  d.extensions = ext ? ext : "";
  d.software = hasExtension(ext, "EGL_MESA_device_software");
  const char* node = nullptr;
  if (hasExtension(ext, "EGL_EXT_device_drm_render_node")) {
    node = api.queryDeviceString(dev, EGL_DRM_RENDER_NODE_FILE_EXT);
  }
  if (node == nullptr && hasExtension(ext, "EGL_EXT_device_drm")) {
    node = api.queryDeviceString(dev, EGL_DRM_DEVICE_FILE_EXT);
  }
  d.drm_node = node ? node : "";
  eglGetError();  // a string the device lacks leaves an error behind; not ours to report
  return d;
}

/// Device-platform displays are one per device and, once initialised, stay so for the process
/// (eglInitialize again is a no-op): eglTerminate would unload the driver (Mesa dlcloses its DRI
/// driver, and with it llvmpipe's LLVM), so the next renderer would pay for loading it again,
/// and the driver's own allocations would turn into leaks LeakSanitizer cannot attribute.
std::mutex g_display_mutex;

class EglContext final : public GlContext {
 public:
  EglContext(EGLDisplay display, EGLContext ctx, EGLSurface surface, std::string where)
      : display_(display), ctx_(ctx), surface_(surface), where_(std::move(where)) {}
  ~EglContext() override {
    if (eglGetCurrentContext() == ctx_) eglRelease();
    eglDestroyContext(display_, ctx_);
    if (surface_ != EGL_NO_SURFACE) eglDestroySurface(display_, surface_);
  }
  EglContext(const EglContext&) = delete;
  EglContext& operator=(const EglContext&) = delete;

  bool bind() {
    detail::enterLibrary(&eglProc, &eglRelease);
    // The API is per thread: a context made current on another thread needs it too.
    return eglBindAPI(EGL_OPENGL_API) && eglMakeCurrent(display_, surface_, surface_, ctx_);
  }
  Expected<void> makeCurrent() override {
    if (!bind()) {
      return fail(ErrorCode::kUnsupported,
                  fmt::format("eglMakeCurrent failed: {} ({}; an EGL context is current on one "
                              "thread at a time)",
                              lastEglError(), where_));
    }
    return detail::useGl(&eglProc);
  }
  /// Reads the strings of the (current) context once: describe() is then right whichever
  /// context is current when it is asked.
  void readStrings() {
    auto str = [](GLenum e) {
      const auto* s = reinterpret_cast<const char*>(glGetString(e));
      return std::string(s ? s : "?");
    };
    description_ =
        fmt::format("{} / {} / {} ({})", str(GL_VENDOR), str(GL_RENDERER), str(GL_VERSION), where_);
  }
  std::string describe() const override { return description_; }

 private:
  EGLDisplay display_;
  EGLContext ctx_;
  EGLSurface surface_;
  std::string where_, description_;
};

}  // namespace

Expected<std::vector<EglDevice>> listEglDevices() {
  auto api = deviceApi();
  if (!api) return std::unexpected(api.error());
  auto raw = queryDevices(*api);
  if (!raw) return std::unexpected(raw.error());
  std::vector<EglDevice> out;
  for (std::size_t i = 0; i < raw->size(); ++i) {
    out.push_back(deviceInfo(*api, (*raw)[i], int(i)));
  }
  return out;
}

Expected<std::unique_ptr<GlContext>> createEglContext(const EglOptions& options,
                                                      int rasterizer_threads) {
  if (rasterizer_threads > 0) {
    setenv("LP_NUM_THREADS", std::to_string(rasterizer_threads).c_str(), 0);
  }
  auto api = deviceApi();
  if (!api) return std::unexpected(api.error());
  auto raw = queryDevices(*api);
  if (!raw) return std::unexpected(raw.error());
  std::vector<EglDevice> devices;
  for (std::size_t i = 0; i < raw->size(); ++i) {
    devices.push_back(deviceInfo(*api, (*raw)[i], int(i)));
  }
  auto picked = pickEglDevice(devices, options);
  if (!picked) return std::unexpected(picked.error());
  const EglDevice& dev = devices[std::size_t(*picked)];
  const std::string name = dev.describe();

  const EGLDisplay display =
      api->getPlatformDisplay(EGL_PLATFORM_DEVICE_EXT, (*raw)[std::size_t(*picked)], nullptr);
  if (display == EGL_NO_DISPLAY) {
    return fail(ErrorCode::kUnsupported,
                fmt::format("{}: eglGetPlatformDisplayEXT(EGL_PLATFORM_DEVICE_EXT) gave no "
                            "display: {}",
                            name, lastEglError()));
  }
  EGLint major = 0, minor = 0;
  {
    std::lock_guard lock(g_display_mutex);
    if (!eglInitialize(display, &major, &minor)) {
      return fail(ErrorCode::kUnsupported,
                  fmt::format("{}: eglInitialize failed: {}", name, lastEglError()));
    }
  }

  const char* ext = eglQueryString(display, EGL_EXTENSIONS);
  const bool egl15 = major > 1 || (major == 1 && minor >= 5);
  if (!egl15 && !hasExtension(ext, "EGL_KHR_create_context")) {
    return fail(ErrorCode::kUnsupported,
                fmt::format("{}: EGL {}.{} without EGL_KHR_create_context cannot ask for an "
                            "OpenGL 4.5 core context",
                            name, major, minor));
  }
  const char* apis = eglQueryString(display, EGL_CLIENT_APIS);
  if (!hasExtension(apis, "OpenGL") || !eglBindAPI(EGL_OPENGL_API)) {
    return fail(ErrorCode::kUnsupported,
                fmt::format("{}: the driver offers no desktop OpenGL through EGL (client APIs: "
                            "{})",
                            name, apis ? apis : "none"));
  }
  const bool surfaceless = hasExtension(ext, "EGL_KHR_surfaceless_context");
  const bool no_config = hasExtension(ext, "EGL_KHR_no_config_context") ||
                         hasExtension(ext, "EGL_MESA_configless_context");
  EGLConfig config = EGL_NO_CONFIG_KHR;
  if (!surfaceless || !no_config) {
    const EGLint config_attribs[] = {EGL_SURFACE_TYPE,
                                     EGL_PBUFFER_BIT,
                                     EGL_RENDERABLE_TYPE,
                                     EGL_OPENGL_BIT,
                                     EGL_RED_SIZE,
                                     8,
                                     EGL_GREEN_SIZE,
                                     8,
                                     EGL_BLUE_SIZE,
                                     8,
                                     EGL_NONE};
    EGLint n = 0;
    if (!eglChooseConfig(display, config_attribs, &config, 1, &n) || n < 1) {
      return fail(ErrorCode::kUnsupported,
                  fmt::format("{}: no EGL config with OpenGL and pbuffers ({})", name,
                              n < 1 ? "none matches" : lastEglError()));
    }
  }
  const EGLint context_attribs[] = {EGL_CONTEXT_MAJOR_VERSION,
                                    4,
                                    EGL_CONTEXT_MINOR_VERSION,
                                    5,
                                    EGL_CONTEXT_OPENGL_PROFILE_MASK,
                                    EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                                    EGL_NONE};
  const EGLContext ctx = eglCreateContext(display, config, EGL_NO_CONTEXT, context_attribs);
  if (ctx == EGL_NO_CONTEXT) {
    return fail(ErrorCode::kUnsupported,
                fmt::format("{}: the driver gives no OpenGL 4.5 core context (eglCreateContext: "
                            "{})",
                            name, lastEglError()));
  }
  EGLSurface surface = EGL_NO_SURFACE;
  if (!surfaceless) {
    const EGLint pbuffer_attribs[] = {EGL_WIDTH, 16, EGL_HEIGHT, 16, EGL_NONE};
    surface = eglCreatePbufferSurface(display, config, pbuffer_attribs);
    if (surface == EGL_NO_SURFACE) {
      const std::string err = lastEglError();
      eglDestroyContext(display, ctx);
      return fail(ErrorCode::kUnsupported,
                  fmt::format("{}: neither EGL_KHR_surfaceless_context nor a pbuffer "
                              "(eglCreatePbufferSurface: {})",
                              name, err));
    }
  }
  auto context = std::make_unique<EglContext>(
      display, ctx, surface,
      fmt::format("{} of {}, EGL {}.{}, {}", name, devices.size(), major, minor,
                  surfaceless ? "surfaceless" : "pbuffer"));
  if (!context->bind()) {
    return fail(ErrorCode::kUnsupported,
                fmt::format("{}: eglMakeCurrent failed: {}", name, lastEglError()));
  }
  if (auto ok = detail::loadGl(&eglProc); !ok) {
    return fail(ok.error().code, fmt::format("{}: {}", name, ok.error().message));
  }
  context->readStrings();
  return std::unique_ptr<GlContext>(std::move(context));
}

}  // namespace relcam::render
