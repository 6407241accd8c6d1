// relcam_spectral_glsl_check: compiles kShiftGlsl in a GL 4.5 core compute shader through
// OSMesa (llvmpipe), uploads the default ShiftTable as documented in spectral.h and compares
// relcamShiftRgb with ShiftTable::evaluate (its CPU twin) and with the exact shiftRgb, for every
// combination of searchlight, colour shift and gamut map. Exit status 0 when the shader matches
// the CPU twin within 1e-4 (relative, floor 1e-5 of the input) and every output is finite and
// non-negative. Built only where OSMesa is found.

#define GL_GLEXT_PROTOTYPES 1
#include <GL/glcorearb.h>
#include <GL/osmesa.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "relcam/spectral/spectral.h"

namespace sp = relcam::spectral;

namespace {

constexpr const char* kMain = R"glsl(
layout(binding = 0) uniform sampler2D shift_table;
layout(std430, binding = 1) readonly buffer Inputs { vec4 inputs[]; };
layout(std430, binding = 2) writeonly buffer Outputs { vec4 outputs[]; };
uniform vec2 ln_range;
uniform int flags;
uniform int count;
void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i >= uint(count)) return;
  vec4 v = inputs[i];
  outputs[i] = vec4(relcamShiftRgb(shift_table, ln_range, v.rgb, v.a, (flags & 1) != 0,
                                   (flags & 2) != 0, (flags & 4) != 0), 0.0);
}
)glsl";

bool compiled(GLuint object, bool program) {
  GLint ok = 0;
  char log[4096] = {};
  if (program) {
    glGetProgramiv(object, GL_LINK_STATUS, &ok);
    glGetProgramInfoLog(object, sizeof log, nullptr, log);
  } else {
    glGetShaderiv(object, GL_COMPILE_STATUS, &ok);
    glGetShaderInfoLog(object, sizeof log, nullptr, log);
  }
  if (!ok) std::fprintf(stderr, "%s failed:\n%s\n", program ? "link" : "compile", log);
  return ok != 0;
}

}  // namespace

int main() {
  const int attribs[] = {OSMESA_FORMAT,
                         OSMESA_RGBA,
                         OSMESA_DEPTH_BITS,
                         0,
                         OSMESA_PROFILE,
                         OSMESA_CORE_PROFILE,
                         OSMESA_CONTEXT_MAJOR_VERSION,
                         4,
                         OSMESA_CONTEXT_MINOR_VERSION,
                         5,
                         0};
  OSMesaContext ctx = OSMesaCreateContextAttribs(attribs, nullptr);
  std::vector<unsigned char> pixels(4 * 4 * 4);
  if (!ctx || !OSMesaMakeCurrent(ctx, pixels.data(), GL_UNSIGNED_BYTE, 4, 4)) {
    std::fprintf(stderr, "no OSMesa GL 4.5 core context\n");
    return 2;
  }
  std::printf("GL %s / %s\n", glGetString(GL_VERSION), glGetString(GL_RENDERER));
  auto built = sp::ShiftTable::build();
  if (!built) return 2;
  const sp::ShiftTable& table = *built;

  const std::string src =
      "#version 450 core\nlayout(local_size_x = 64) in;\n" + std::string(sp::kShiftGlsl) + kMain;
  const GLuint shader = glCreateShader(GL_COMPUTE_SHADER);
  const char* text = src.c_str();
  glShaderSource(shader, 1, &text, nullptr);
  glCompileShader(shader);
  if (!compiled(shader, false)) return 1;
  const GLuint prog = glCreateProgram();
  glAttachShader(prog, shader);
  glLinkProgram(prog);
  if (!compiled(prog, true)) return 1;

  // The documented upload: RGBA32F, width = size, height = 7, texelFetch only.
  GLuint tex = 0;
  glGenTextures(1, &tex);
  glActiveTexture(GL_TEXTURE0);
  glBindTexture(GL_TEXTURE_2D, tex);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA32F, table.size(), sp::kBasisCount, 0, GL_RGBA, GL_FLOAT,
               table.texels().data());

  const std::vector<Eigen::Vector3f> colours = {{1, 1, 1},
                                                {0.18f, 0.18f, 0.18f},
                                                {1, 0, 0},
                                                {0, 1, 0},
                                                {0, 0, 1},
                                                {0, 1, 1},
                                                {1, 0, 1},
                                                {1, 1, 0},
                                                {0.242f, 0.617f, 0.831f},
                                                {0.09f, 0.15f, 0.03f},
                                                {0.62f, 0.40f, 0.29f},
                                                {0.9f, 0.1f, 0.5f},
                                                {0, 0, 0},
                                                {1e6f, 2e5f, 3.0f}};
  std::vector<float> in;
  constexpr int kRatios = 997;
  for (const auto& c : colours) {
    for (int k = 0; k < kRatios; ++k) {
      const double d = std::exp(std::log(1.0 / 50) + (k + 0.37) * 2 * std::log(50.0) / kRatios);
      in.insert(in.end(), {c.x(), c.y(), c.z(), static_cast<float>(d)});
    }
  }
  const int count = static_cast<int>(in.size() / 4);
  GLuint bufs[2];
  glGenBuffers(2, bufs);
  glBindBuffer(GL_SHADER_STORAGE_BUFFER, bufs[0]);
  glBufferData(GL_SHADER_STORAGE_BUFFER, static_cast<GLsizeiptr>(in.size() * 4), in.data(),
               GL_STATIC_DRAW);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 1, bufs[0]);
  glBindBuffer(GL_SHADER_STORAGE_BUFFER, bufs[1]);
  glBufferData(GL_SHADER_STORAGE_BUFFER, static_cast<GLsizeiptr>(in.size() * 4), nullptr,
               GL_STATIC_READ);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 2, bufs[1]);
  glUseProgram(prog);
  glUniform1i(glGetUniformLocation(prog, "shift_table"), 0);
  glUniform2f(glGetUniformLocation(prog, "ln_range"), table.lnRatioMin(), table.lnRatioMax());
  glUniform1i(glGetUniformLocation(prog, "count"), count);

  bool pass = true;
  for (int flags = 0; flags < 8; ++flags) {
    glUniform1i(glGetUniformLocation(prog, "flags"), flags);
    glDispatchCompute(static_cast<GLuint>((count + 63) / 64), 1, 1);
    glMemoryBarrier(GL_BUFFER_UPDATE_BARRIER_BIT);
    std::vector<float> out(in.size());
    glBindBuffer(GL_SHADER_STORAGE_BUFFER, bufs[1]);
    glGetBufferSubData(GL_SHADER_STORAGE_BUFFER, 0, static_cast<GLsizeiptr>(out.size() * 4),
                       out.data());
    const sp::Options o{.searchlight = (flags & 1) != 0,
                        .colour_shift = (flags & 2) != 0,
                        .gamut = (flags & 4) ? sp::GamutMap::kDesaturate : sp::GamutMap::kClamp};
    double vs_cpu = 0.0, vs_exact = 0.0;
    int bad = 0;
    for (int i = 0; i < count; ++i) {
      const Eigen::Vector3f c(in[4 * i], in[4 * i + 1], in[4 * i + 2]);
      const double d = in[4 * i + 3];
      const Eigen::Vector3f g(out[4 * i], out[4 * i + 1], out[4 * i + 2]);
      const Eigen::Vector3f cpu = table.evaluate(c, d, o);
      const Eigen::Vector3f exact = sp::shiftRgb(c, d, o);
      const double floor = 1e-5 * c.maxCoeff() * (o.searchlight ? std::pow(d, 4) : 1.0);
      const double r1 = std::max(static_cast<double>(cpu.cwiseAbs().maxCoeff()), floor);
      const double r2 = std::max(static_cast<double>(exact.cwiseAbs().maxCoeff()), floor);
      if (r1 > 0) vs_cpu = std::max(vs_cpu, (g - cpu).cwiseAbs().maxCoeff() / r1);
      if (r2 > 0) vs_exact = std::max(vs_exact, (g - exact).cwiseAbs().maxCoeff() / r2);
      if (!std::isfinite(g.sum()) || g.minCoeff() < 0.0f) ++bad;
    }
    std::printf(
        "searchlight %d colour %d desaturate %d: %d samples, GLSL vs evaluate %.3g, "
        "GLSL vs shiftRgb %.3g, bad %d\n",
        flags & 1, (flags >> 1) & 1, (flags >> 2) & 1, count, vs_cpu, vs_exact, bad);
    pass = pass && vs_cpu < 1e-4 && bad == 0;
  }
  OSMesaDestroyContext(ctx);
  std::printf("%s\n", pass ? "PASS" : "FAIL");
  return pass ? 0 : 1;
}
