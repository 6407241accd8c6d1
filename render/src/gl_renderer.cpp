#include <glad/gl.h>
//
#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>

#include "gl_loader.h"
#include "relcam/render/gl_backend.h"
#include "relcam/spectral/shift_glsl.h"
#include "relcam/spectral/spectral.h"

namespace relcam::render {

namespace detail {
extern const std::string_view kVertexShader;
extern const std::string_view kFragmentShader;

namespace {
ProcLoader g_loader = nullptr;
ProcLoader g_loaded = nullptr;  // the loader of the functions loaded now (null: none, or failed)
GLADapiproc loadProc(const char* name) { return reinterpret_cast<GLADapiproc>(g_loader(name)); }
}  // namespace

Expected<void> loadGl(ProcLoader loader) {
  g_loader = loader;
  g_loaded = nullptr;
  const int version = gladLoadGL(&loadProc);
  if (version == 0) return fail(ErrorCode::kUnsupported, "could not load OpenGL functions");
  if (GLAD_VERSION_MAJOR(version) < 4 ||
      (GLAD_VERSION_MAJOR(version) == 4 && GLAD_VERSION_MINOR(version) < 5)) {
    return fail(ErrorCode::kUnsupported,
                fmt::format("OpenGL 4.5 core is needed; the context offers {}.{}",
                            GLAD_VERSION_MAJOR(version), GLAD_VERSION_MINOR(version)));
  }
  g_loaded = loader;
  return {};
}

Expected<void> useGl(ProcLoader loader) {
  if (loader == g_loaded) return {};
  return loadGl(loader);
}

namespace {
ProcLoader g_library = nullptr;
ReleaseCurrent g_library_release = nullptr;
}  // namespace

void enterLibrary(ProcLoader loader, ReleaseCurrent release) {
  if (g_library != nullptr && g_library != loader && g_library_release != nullptr) {
    g_library_release();
  }
  g_library = loader;
  g_library_release = release;
}

std::string glDescribe() {
  auto str = [](GLenum e) {
    const auto* s = reinterpret_cast<const char*>(glGetString(e));
    return std::string(s ? s : "?");
  };
  return fmt::format("{} / {}", str(GL_RENDERER), str(GL_VERSION));
}
}  // namespace detail

std::string_view fragmentShaderSource() { return detail::kFragmentShader; }

Expected<FilterSpec> parseFilter(std::string_view name) {
  FilterSpec f;
  auto number = [&](std::string_view digits, int lo, int hi) -> Expected<int> {
    int v = 0;
    auto [p, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), v);
    if (ec != std::errc() || p != digits.data() + digits.size() || v < lo || v > hi) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("filter '{}': the number must be in {}..{}", name, lo, hi));
    }
    return v;
  };
  if (name == "nearest") {
    f.filter = Filter::kNearest;
  } else if (name == "bilinear") {
    f.filter = Filter::kBilinear;
  } else if (name == "trilinear") {
    f.filter = Filter::kTrilinear;
  } else if (name.starts_with("footprint")) {
    f.filter = Filter::kFootprint;
    if (name.size() > 9) {
      auto n = number(name.substr(9), 2, 64);
      if (!n) return std::unexpected(n.error());
      f.max_taps = *n;
    }
  } else if (name.starts_with("ss") && name.size() > 2) {
    f.filter = Filter::kSupersample;
    auto n = number(name.substr(2), 1, 16);
    if (!n) return std::unexpected(n.error());
    f.supersample = *n;
  } else {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("unknown filter '{}' (nearest, bilinear, trilinear, footprint[N], "
                            "ssN)",
                            name));
  }
  return f;
}

std::string filterName(const FilterSpec& f) {
  switch (f.filter) {
    case Filter::kNearest: return "nearest";
    case Filter::kBilinear: return "bilinear";
    case Filter::kTrilinear: return "trilinear";
    case Filter::kFootprint: return fmt::format("footprint{}", f.max_taps);
    case Filter::kSupersample: return fmt::format("ss{}", f.supersample);
  }
  return "?";
}

struct GlRenderer::Impl {
  GLuint program = 0, vao = 0, vertex_shader = 0;  ///< program: the variant in use
  std::map<std::string, GLuint> programs;          ///< variant key -> linked program
  GLuint cube = 0, samplers[3] = {0, 0, 0};        // nearest, linear, mipmapped
  GLuint table_buffer = 0, table_texture = 0;
  GLuint fbo = 0, colour = 0;
  GLuint shift_texture = 0;
  float ln_ratio_min = 0, ln_ratio_max = 0;
  int fbo_w = 0, fbo_h = 0;
  bool have_panorama = false, have_view = false;

  // The view (setView), applied to whichever variant draws.
  Vec3 axis = Vec3::UnitX(), boost_dir = Vec3::UnitX();
  double beta = 0.0, sr_beta = 0.0;
  bool boosted = false, closed_form = false;
  float seg0[4 * kMaxGpuSegments] = {}, seg1[4 * kMaxGpuSegments] = {};
  int escaped[kMaxGpuSegments] = {};
  int nseg = 0;

  ~Impl() {
    for (auto& [key, p] : programs) glDeleteProgram(p);
    if (vertex_shader) glDeleteShader(vertex_shader);
    if (vao) glDeleteVertexArrays(1, &vao);
    if (cube) glDeleteTextures(1, &cube);
    glDeleteSamplers(3, samplers);
    if (table_texture) glDeleteTextures(1, &table_texture);
    if (table_buffer) glDeleteBuffers(1, &table_buffer);
    if (colour) glDeleteTextures(1, &colour);
    if (fbo) glDeleteFramebuffers(1, &fbo);
    if (shift_texture) glDeleteTextures(1, &shift_texture);
  }

  /// The spectral shift table (docs/colour.md), uploaded at first use.
  Expected<void> ensureShiftTable() {
    if (shift_texture) return {};
    auto table = spectral::ShiftTable::build();
    if (!table) return fail(ErrorCode::kNumerical, "colour shift table: " + table.error());
    glGenTextures(1, &shift_texture);
    glBindTexture(GL_TEXTURE_2D, shift_texture);
    glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA32F, table->size(), 7, 0, GL_RGBA, GL_FLOAT,
                 table->texels().data());
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAX_LEVEL, 0);
    ln_ratio_min = table->lnRatioMin();
    ln_ratio_max = table->lnRatioMax();
    return {};
  }

  GLint loc(const char* name) const { return glGetUniformLocation(program, name); }

  /// The program specialised for one combination of the compile-time switches.
  Expected<GLuint> variant(int projection, bool boost, bool closed, int filter, bool doppler,
                           int nseg, int ss);
};

namespace {

/// The info log of a shader or program (glGetShaderInfoLog or glGetProgramInfoLog).
template <class Getter>
std::string infoLog(GLuint object, Getter get) {
  char log[4096];
  GLsizei n = 0;
  get(object, sizeof log, &n, log);
  return std::string(log, std::size_t(std::max<GLsizei>(n, 0)));
}

Expected<GLuint> compile(GLenum type, std::string_view src) {
  GLuint s = glCreateShader(type);
  const char* text = src.data();
  const GLint len = GLint(src.size());
  glShaderSource(s, 1, &text, &len);
  glCompileShader(s);
  GLint ok = 0;
  glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    const std::string log = infoLog(s, glGetShaderInfoLog);
    glDeleteShader(s);
    return fail(ErrorCode::kUnsupported, "shader compilation failed: " + log);
  }
  return s;
}

std::string glErrors() {
  std::string out;
  for (GLenum e = glGetError(); e != GL_NO_ERROR; e = glGetError()) {
    out += fmt::format("{}0x{:04x}", out.empty() ? "" : ", ", e);
  }
  return out;
}

}  // namespace

GlRenderer::GlRenderer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
GlRenderer::~GlRenderer() = default;

Expected<GLuint> GlRenderer::Impl::variant(int projection, bool boost, bool closed, int filter,
                                           bool doppler, int runs, int ss) {
  const std::string defines = fmt::format(
      "#define RELCAM_PROJECTION {}\n#define RELCAM_BOOST {}\n#define RELCAM_MAP {}\n"
      "#define RELCAM_FILTER {}\n#define RELCAM_DOPPLER {}\n#define RELCAM_NSEG {}\n"
      "#define RELCAM_SS {}\n",
      projection, boost ? 1 : 0, closed ? 1 : 0, filter, doppler ? 1 : 0, runs, ss);
  if (auto it = programs.find(defines); it != programs.end()) return it->second;
  std::string fragment = "#version 450 core\n" + defines + std::string(detail::kFragmentShader);
  const std::string_view marker = "//@SHIFT_GLSL@";
  fragment.replace(fragment.find(marker), marker.size(), spectral::kShiftGlsl);
  auto fs = compile(GL_FRAGMENT_SHADER, fragment);
  if (!fs) return std::unexpected(fs.error());
  const GLuint prog = glCreateProgram();
  glAttachShader(prog, vertex_shader);
  glAttachShader(prog, *fs);
  glLinkProgram(prog);
  glDeleteShader(*fs);
  GLint ok = 0;
  glGetProgramiv(prog, GL_LINK_STATUS, &ok);
  if (!ok) {
    const std::string log = infoLog(prog, glGetProgramInfoLog);
    glDeleteProgram(prog);
    return fail(ErrorCode::kUnsupported, "shader link failed: " + log);
  }
  programs.emplace(defines, prog);
  return prog;
}

Expected<std::unique_ptr<GlRenderer>> GlRenderer::create() {
  auto impl = std::make_unique<Impl>();
  auto vs = compile(GL_VERTEX_SHADER, detail::kVertexShader);
  if (!vs) return std::unexpected(vs.error());
  impl->vertex_shader = *vs;
  // The common variant now, so that a broken shader fails here rather than at the first frame.
  if (auto p = impl->variant(0, false, false, int(Filter::kBilinear), false, 2, 1); !p) {
    return std::unexpected(p.error());
  }
  glGenVertexArrays(1, &impl->vao);
  glGenSamplers(3, impl->samplers);
  const GLenum min_filters[3] = {GL_NEAREST, GL_LINEAR, GL_LINEAR_MIPMAP_LINEAR};
  for (int i = 0; i < 3; ++i) {
    glSamplerParameteri(impl->samplers[i], GL_TEXTURE_MIN_FILTER, GLint(min_filters[i]));
    glSamplerParameteri(impl->samplers[i], GL_TEXTURE_MAG_FILTER, i == 0 ? GL_NEAREST : GL_LINEAR);
    glSamplerParameteri(impl->samplers[i], GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glSamplerParameteri(impl->samplers[i], GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  }
  glEnable(GL_TEXTURE_CUBE_MAP_SEAMLESS);
  if (auto e = glErrors(); !e.empty()) {
    return fail(ErrorCode::kUnsupported, fmt::format("OpenGL set-up failed: {}", e));
  }
  return std::unique_ptr<GlRenderer>(new GlRenderer(std::move(impl)));
}

Expected<void> GlRenderer::setPanorama(const CubeFaces& faces, bool full_float) {
  const int n = faces[0].width;
  GLint max_size = 0;
  glGetIntegerv(GL_MAX_CUBE_MAP_TEXTURE_SIZE, &max_size);
  if (n < 1 || n > max_size) {
    return fail(ErrorCode::kUnsupported,
                fmt::format("cube face of {} texels outside 1..{}", n, max_size));
  }
  for (const Image& f : faces) {
    if (f.width != n || f.height != n) {
      return fail(ErrorCode::kInvalidArgument, "cube faces must be square and of equal size");
    }
  }
  if (impl_->cube) glDeleteTextures(1, &impl_->cube);
  glGenTextures(1, &impl_->cube);
  glBindTexture(GL_TEXTURE_CUBE_MAP, impl_->cube);
  const int levels = 1 + int(std::floor(std::log2(double(n))));
  glTexStorage2D(GL_TEXTURE_CUBE_MAP, levels, full_float ? GL_RGBA32F : GL_RGBA16F, n, n);
  for (int f = 0; f < 6; ++f) {
    glTexSubImage2D(GLenum(GL_TEXTURE_CUBE_MAP_POSITIVE_X + f), 0, 0, 0, n, n, GL_RGBA, GL_FLOAT,
                    faces[std::size_t(f)].rgba.data());
  }
  glGenerateMipmap(GL_TEXTURE_CUBE_MAP);
  if (auto e = glErrors(); !e.empty()) {
    return fail(ErrorCode::kUnsupported, fmt::format("panorama upload failed: {}", e));
  }
  impl_->have_panorama = true;
  return {};
}

Expected<void> GlRenderer::setView(const GpuTable& table, const ViewSpec& spec) {
  Impl& m = *impl_;
  m.axis = MetricFrame::fromAxis(spec.axis_yaw, spec.axis_pitch).a;
  m.boosted = spec.boost && spec.boost->beta != 0.0;
  if (m.boosted) {
    m.beta = spec.boost->beta;
    m.boost_dir = spec.boost->direction.normalized();
  }
  m.closed_form = table.sr_beta.has_value();
  if (m.closed_form) {
    m.sr_beta = *table.sr_beta;
    m.nseg = 0;
    m.have_view = true;
    return {};
  }
  if (table.segments.size() > std::size_t(kMaxGpuSegments) || table.texels.empty()) {
    return fail(ErrorCode::kInvalidArgument, "GPU table: no texels or too many segments");
  }
  std::fill(std::begin(m.seg0), std::end(m.seg0), 0.0f);
  std::fill(std::begin(m.seg1), std::end(m.seg1), 0.0f);
  std::fill(std::begin(m.escaped), std::end(m.escaped), 0);
  for (std::size_t k = 0; k < table.segments.size(); ++k) {
    const GpuSegment& s = table.segments[k];
    m.seg0[4 * k + 0] = float(s.c_lo);
    m.seg0[4 * k + 1] = float(s.c_hi);
    m.seg0[4 * k + 2] = float(s.edge_pole_distance);
    m.seg0[4 * k + 3] =
        float(s.coord == GpuCoord::kLogEdge ? (s.c_edge < 0.0 ? 2 : 3) : int(s.coord));
    m.seg1[4 * k + 0] = float(s.coord0);
    m.seg1[4 * k + 1] = float(s.inv_step);
    m.seg1[4 * k + 2] = float(s.first);
    m.seg1[4 * k + 3] = float(s.count);
    m.escaped[k] = s.status == physics::RayStatus::kEscaped ? 1 : 0;
  }
  m.nseg = int(table.segments.size());
  if (!m.table_buffer) glGenBuffers(1, &m.table_buffer);
  glBindBuffer(GL_TEXTURE_BUFFER, m.table_buffer);
  glBufferData(GL_TEXTURE_BUFFER, GLsizeiptr(table.texels.size() * sizeof(float)),
               table.texels.data(), GL_STATIC_DRAW);
  if (!m.table_texture) glGenTextures(1, &m.table_texture);
  glBindTexture(GL_TEXTURE_BUFFER, m.table_texture);
  glTexBuffer(GL_TEXTURE_BUFFER, GL_RGBA32F, m.table_buffer);
  if (auto e = glErrors(); !e.empty()) {
    return fail(ErrorCode::kUnsupported, fmt::format("table upload failed: {}", e));
  }
  m.have_view = true;
  return {};
}

Expected<void> GlRenderer::draw(const FrameSettings& s, int viewport_w, int viewport_h,
                                bool flip_rows) {
  Impl& m = *impl_;
  if (!m.have_panorama || !m.have_view) {
    return fail(ErrorCode::kInvalidArgument, "draw: panorama and view must be set first");
  }
  if (auto ok = s.camera.validate(); !ok) return ok;
  const int ss = s.filter.filter == Filter::kSupersample ? std::max(1, s.filter.supersample) : 1;
  auto prog = m.variant(int(s.camera.projection), m.boosted, m.closed_form, int(s.filter.filter),
                        s.doppler, m.closed_form ? 0 : m.nseg, ss);
  if (!prog) return std::unexpected(prog.error());
  m.program = *prog;
  glUseProgram(m.program);
  glViewport(0, 0, viewport_w, viewport_h);
  glUniform1f(m.loc("u_flip"), flip_rows ? 1.0f : 0.0f);
  glUniform3f(m.loc("u_axis"), float(m.axis.x()), float(m.axis.y()), float(m.axis.z()));
  if (m.boosted) {
    const double omb = 1.0 - m.beta;
    glUniform3f(m.loc("u_boost_dir"), float(m.boost_dir.x()), float(m.boost_dir.y()),
                float(m.boost_dir.z()));
    glUniform1f(m.loc("u_beta"), float(m.beta));
    glUniform1f(m.loc("u_one_minus_beta"), float(omb));
    glUniform1f(m.loc("u_gamma"), float(1.0 / std::sqrt(omb * (1.0 + m.beta))));
  }
  if (m.closed_form) {
    glUniform1f(m.loc("u_sr_beta"), float(m.sr_beta));
    glUniform1f(m.loc("u_sr_one_minus_beta"), float(1.0 - m.sr_beta));
    glUniform1f(m.loc("u_sr_gamma"), float(1.0 / std::sqrt((1.0 - m.sr_beta) * (1.0 + m.sr_beta))));
  } else {
    glUniform4fv(m.loc("u_seg0"), kMaxGpuSegments, m.seg0);
    glUniform4fv(m.loc("u_seg1"), kMaxGpuSegments, m.seg1);
    glUniform1iv(m.loc("u_seg_escaped"), kMaxGpuSegments, m.escaped);
  }
  glUniform2f(m.loc("u_size"), float(s.camera.width), float(s.camera.height));
  glUniform1f(m.loc("u_focal"), float(s.camera.focalPx()));
  const Eigen::Matrix3f r = s.camera.toWorld().cast<float>();
  glUniformMatrix3fv(m.loc("u_cam_to_world"), 1, GL_FALSE, r.data());  // column-major
  glUniform1i(m.loc("u_max_taps"), std::max(2, s.filter.max_taps));
  glUniform1f(m.loc("u_lod_scale"), float(std::exp2(s.lod_bias)));
  glUniform4f(m.loc("u_no_source"), s.no_source.x(), s.no_source.y(), s.no_source.z(),
              s.no_source.w());
  // Every sampler keeps its own unit even when unused: two sampler types on one unit are an
  // error at draw time.
  glUniform1i(m.loc("u_shift"), 2);
  glUniform1i(m.loc("u_searchlight"), s.searchlight ? 1 : 0);
  if (s.doppler) {
    if (auto ok = m.ensureShiftTable(); !ok) return ok;
    glActiveTexture(GL_TEXTURE2);
    glBindTexture(GL_TEXTURE_2D, m.shift_texture);
    glUniform2f(m.loc("u_ln_ratio_range"), m.ln_ratio_min, m.ln_ratio_max);
  }
  glActiveTexture(GL_TEXTURE0);
  glBindTexture(GL_TEXTURE_CUBE_MAP, m.cube);
  const int sampler =
      s.filter.filter == Filter::kNearest                                                ? 0
      : (s.filter.filter == Filter::kTrilinear || s.filter.filter == Filter::kFootprint) ? 2
                                                                                         : 1;
  glBindSampler(0, m.samplers[sampler]);
  glUniform1i(m.loc("u_pano"), 0);
  glActiveTexture(GL_TEXTURE1);
  glBindTexture(GL_TEXTURE_BUFFER, m.table_texture);
  glUniform1i(m.loc("u_table"), 1);
  glBindVertexArray(m.vao);
  glDrawArrays(GL_TRIANGLES, 0, 3);
  if (auto e = glErrors(); !e.empty()) {
    return fail(ErrorCode::kUnsupported, fmt::format("draw failed: {}", e));
  }
  return {};
}

Expected<Image> GlRenderer::render(const FrameSettings& s, FrameTiming* timing) {
  Impl& m = *impl_;
  const int w = s.camera.width, h = s.camera.height;
  if (auto ok = s.camera.validate(); !ok) return std::unexpected(ok.error());
  if (m.fbo_w != w || m.fbo_h != h) {
    if (m.colour) glDeleteTextures(1, &m.colour);
    if (!m.fbo) glGenFramebuffers(1, &m.fbo);
    glGenTextures(1, &m.colour);
    glBindTexture(GL_TEXTURE_2D, m.colour);
    glTexStorage2D(GL_TEXTURE_2D, 1, GL_RGBA32F, w, h);
    glBindFramebuffer(GL_FRAMEBUFFER, m.fbo);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, m.colour, 0);
    if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) {
      return fail(ErrorCode::kUnsupported, "float framebuffer incomplete");
    }
    m.fbo_w = w;
    m.fbo_h = h;
  }
  glBindFramebuffer(GL_FRAMEBUFFER, m.fbo);
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  if (auto ok = draw(s, w, h, true); !ok) return std::unexpected(ok.error());
  glFinish();
  const auto t1 = Clock::now();
  // The image was drawn upside down (u_flip), so GL's bottom-first rows come out top-first.
  Image out(w, h);
  glPixelStorei(GL_PACK_ALIGNMENT, 4);
  glReadPixels(0, 0, w, h, GL_RGBA, GL_FLOAT, out.rgba.data());
  const auto t2 = Clock::now();
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  if (auto e = glErrors(); !e.empty()) {
    return fail(ErrorCode::kUnsupported, fmt::format("readback failed: {}", e));
  }
  if (timing) {
    timing->draw_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
    timing->readback_ms = std::chrono::duration<double, std::milli>(t2 - t1).count();
  }
  return out;
}

}  // namespace relcam::render
