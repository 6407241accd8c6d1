// The GLSL of the OpenGL backend. The CPU mirror of lookupTable and mapView is
// view_map.cpp (lookupGpuTable, evalGpuTable); keep the two in step.
#include <string_view>

namespace relcam::render::detail {

extern const std::string_view kVertexShader;
extern const std::string_view kFragmentShader;

const std::string_view kVertexShader = R"glsl(#version 450 core
// One triangle covering the viewport; no vertex buffers.
void main() {
  vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
)glsl";

// The fragment shader is compiled once per variant: GlRenderer prepends #version and
//   RELCAM_PROJECTION (0 pinhole, 1 equirect, 2 fisheye), RELCAM_BOOST (0/1),
//   RELCAM_MAP (0 texel table, 1 special relativity in closed form),
//   RELCAM_FILTER (0 nearest, 1 bilinear, 2 trilinear, 3 footprint, 4 supersample),
//   RELCAM_DOPPLER (0/1), RELCAM_NSEG (texel runs of the table), RELCAM_SS (N of N x N)
// so that every branch on them folds away: llvmpipe executes masked-off code, and one shader
// with all paths costs about 25x a specialised one per 1080p frame.
const std::string_view kFragmentShader = R"glsl(
layout(location = 0) out vec4 o_color;
uniform float u_flip;         // 1: image row 0 at the framebuffer's bottom (readback order)

uniform vec2 u_size;          // output width, height (pixels)
uniform float u_focal;        // pixels
uniform mat3 u_cam_to_world;
uniform vec3 u_boost_dir;
uniform float u_beta, u_gamma, u_one_minus_beta;
uniform vec3 u_axis;          // the metric's axis a (world)
uniform float u_sr_beta, u_sr_gamma, u_sr_one_minus_beta;
uniform vec4 u_seg0[16];      // c_lo, c_hi, edge distance from its pole, coordinate kind
uniform vec4 u_seg1[16];       // coord0, inv_step, first texel, texel count
uniform int u_seg_escaped[16];
uniform samplerBuffer u_table;  // RGBA32F: cos theta_src, B cos dphi, B sin dphi, ln ratio
uniform samplerCube u_pano;
uniform int u_max_taps;       // footprint: taps along the major axis
uniform float u_lod_scale;    // 2^lod_bias
uniform vec4 u_no_source;
uniform int u_searchlight;    // colour shift from freq_ratio (docs/colour.md)
uniform sampler2D u_shift;
uniform vec2 u_ln_ratio_range;

//@SHIFT_GLSL@

vec4 shifted(vec4 c, float lnr) {
  if (RELCAM_DOPPLER == 0) return c;
  return vec4(relcamShiftRgb(u_shift, u_ln_ratio_range, c.rgb, exp(lnr), u_searchlight != 0,
                             true, true), c.a);
}

const float PI = 3.14159265358979;

// Camera-frame direction of pixel coordinates p (x right, y down), in the world.
bool cameraDir(vec2 p, out vec3 d) {
  vec2 q = p - 0.5 * u_size;
  d = vec3(1.0, 0.0, 0.0);
  if (RELCAM_PROJECTION == 0) {
    d = normalize(vec3(u_focal, -q.x, -q.y));
  } else if (RELCAM_PROJECTION == 1) {
    float yaw = (p.x / u_size.x - 0.5) * 2.0 * PI;
    float pitch = (0.5 - p.y / u_size.y) * PI;
    d = vec3(cos(pitch) * cos(yaw), -cos(pitch) * sin(yaw), sin(pitch));
  } else {
    float r = length(q);
    float th = r / u_focal;
    if (th > PI) return false;
    float s = r > 0.0 ? sin(th) / r : 0.0;
    d = vec3(cos(th), -q.x * s, -q.y * s);
  }
  d = u_cam_to_world * d;
  return true;
}

// physics.md section 5: the reference-frame direction of a boosted observer's view n'.
vec3 boostDir(vec3 np, out float doppler) {
  doppler = 1.0;
  if (RELCAM_BOOST == 0) return np;
  float mu = dot(u_boost_dir, np);
  vec3 dv = u_boost_dir - np;
  float one_minus_mu = 0.5 * dot(dv, dv);
  doppler = 1.0 / (u_gamma * (u_one_minus_beta + u_beta * one_minus_mu));
  vec3 perp = np - mu * u_boost_dir;
  return normalize(perp + u_gamma * (u_one_minus_beta - one_minus_mu) * u_boost_dir);
}

struct Lookup {
  bool ok;
  float A, P, Q, lnr;   // cos theta_src, B cos dphi, B sin dphi, ln ratio
  float dA, dP, dQ;     // d/dc
};

// c = n . a with 1 - c and 1 + c computed without cancellation (|n -+ a|^2 / 2): near the
// poles float32 c itself has too few digits for the coordinates below.
Lookup lookupTable(float c, float omc, float opc) {
  Lookup L = Lookup(false, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
  if (RELCAM_MAP == 1) {
    // 1 - beta c and c - beta from 1 - beta and 1 - c: no cancellation in the forward cone.
    float den = u_sr_one_minus_beta + u_sr_beta * omc;
    L.ok = true;
    L.A = (u_sr_one_minus_beta - omc) / den;
    L.P = 1.0 / (u_sr_gamma * den);
    L.lnr = log(L.P);
    L.dA = (1.0 - u_sr_beta * u_sr_beta) / (den * den);
    L.dP = u_sr_beta / (u_sr_gamma * den * den);
    return L;
  }
  // The runs are sorted by c, descending, and tile [-1, 1]: the run of c is the number of
  // runs whose lower end lies above it. Branch-free, one pair of fetches (llvmpipe pays for
  // every masked-off path, so no search loop with early returns).
  int k = 0;
  for (int j = 0; j + 1 < RELCAM_NSEG; ++j) k += c < u_seg0[j].x ? 1 : 0;
  vec4 s0 = u_seg0[k];
  vec4 s1 = u_seg1[k];
  // kind 0: u = sqrt(1 - c); 1: u = sqrt(1 + c); 2, 3: y = -ln(c - c_edge) for an edge in
  // the southern (2) or northern (3) hemisphere, s0.z = 1 + c_edge or 1 - c_edge.
  int kind = int(s0.w + 0.5);
  float dist = max(kind == 2 ? opc - s0.z : s0.z - omc, 1e-30);
  float coord = kind == 0 ? sqrt(omc) : kind == 1 ? sqrt(opc) : -log(dist);
  float t = clamp((coord - s1.x) * s1.y, 0.0, max(s1.w - 1.0, 0.0));
  float i0 = max(min(floor(t), s1.w - 2.0), 0.0);
  float f = t - i0;
  int base = int(s1.z) + int(i0);
  vec4 a = texelFetch(u_table, base);
  vec4 b = texelFetch(u_table, base + 1);
  vec4 v = mix(a, b, f);
  float half_step = 0.5 / max(s1.y, 1e-30);
  float dcoord = kind == 0 ? -0.5 / max(coord, half_step)
               : kind == 1 ? 0.5 / max(coord, half_step) : -1.0 / dist;
  vec4 dv = (b - a) * (s1.y * dcoord);
  L.ok = u_seg_escaped[k] != 0;
  L.A = v.x; L.P = v.y; L.Q = v.z; L.lnr = v.w;
  L.dA = dv.x; L.dP = dv.y; L.dQ = dv.z;
  return L;
}

struct Mapped {
  bool ok;
  vec3 n;      // reference-frame view direction
  float c;     // n . a
  vec3 S;      // unnormalised source direction
  float lnr;   // ln(nu_obs / nu_src), boost included
  Lookup L;
};

Mapped mapView(vec3 v) {
  Mapped m;
  float doppler;
  m.n = boostDir(v, doppler);
  m.c = clamp(dot(m.n, u_axis), -1.0, 1.0);
  vec3 dm = m.n - u_axis, dp = m.n + u_axis;
  m.L = lookupTable(m.c, 0.5 * dot(dm, dm), 0.5 * dot(dp, dp));
  m.ok = m.L.ok;
  vec3 t = m.n - m.c * u_axis;
  m.S = m.L.A * u_axis + m.L.P * t + m.L.Q * cross(u_axis, t);
  m.lnr = m.L.lnr + log(doppler);
  return m;
}

// The map's analytic Jacobian applied to a change dn of the reference-frame view direction:
// the change of the unit source direction.
vec3 sourceDerivative(Mapped m, vec3 dn) {
  float dc = dot(u_axis, dn);
  vec3 t = m.n - m.c * u_axis;
  vec3 dt = dn - dc * u_axis;
  vec3 at = cross(u_axis, t);
  vec3 dS = dc * (m.L.dA * u_axis + m.L.dP * t + m.L.dQ * at) + m.L.P * dt +
            m.L.Q * cross(u_axis, dt);
  float len = length(m.S);
  vec3 s = m.S / len;
  return (dS - s * dot(s, dS)) / len;
}

// Anisotropic footprint: Gaussian-weighted taps (sigma = half a pixel) along the major axis of
// the pixel's footprint, each filtered isotropically at the (widened) minor-axis size.
vec4 footprint(vec3 s, vec3 gx, vec3 gy) {
  float lx = length(gx), ly = length(gy);
  vec3 major = lx >= ly ? gx : gy;
  vec3 minor = lx >= ly ? gy : gx;
  float lM = max(lx, ly), lm = min(lx, ly);
  int taps = int(clamp(ceil(2.0 * lM / max(lm, 1e-20)), 1.0, float(u_max_taps)));
  if (taps <= 1) return textureGrad(u_pano, s, gx * u_lod_scale, gy * u_lod_scale);
  float lm_eff = max(lm, 2.0 * lM / float(taps));
  vec3 minor_dir = lm > 0.0 ? minor / lm : normalize(cross(s, major));
  vec3 g1 = minor_dir * lm_eff * u_lod_scale;
  vec3 g2 = (major / lM) * lm_eff * u_lod_scale;
  vec4 sum = vec4(0.0);
  float wsum = 0.0;
  for (int k = 0; k < taps; ++k) {
    float o = (float(k) + 0.5) / float(taps) * 2.0 - 1.0;  // pixels, in [-1, 1]
    float w = exp(-2.0 * o * o);
    sum += w * textureGrad(u_pano, normalize(s + o * major), g1, g2);
    wsum += w;
  }
  return sum / wsum;
}

vec4 sampleSource(vec2 p, Mapped m);

vec4 shade(vec2 p) {
  vec3 v;
  if (!cameraDir(p, v)) return u_no_source;
  Mapped m = mapView(v);
  if (!m.ok) return u_no_source;
  return shifted(sampleSource(p, m), m.lnr);
}

vec4 sampleSource(vec2 p, Mapped m) {
  vec3 s = normalize(m.S);
  if (RELCAM_FILTER <= 1) return textureLod(u_pano, s, 0.0);
  // Pixel derivatives of the reference-frame view direction: central differences through the
  // camera and the boost (smooth, analytic); the map's part is the analytic Jacobian.
  vec3 a0, a1, b0, b1;
  bool ok = cameraDir(p - vec2(0.5, 0.0), a0) && cameraDir(p + vec2(0.5, 0.0), a1) &&
            cameraDir(p - vec2(0.0, 0.5), b0) && cameraDir(p + vec2(0.0, 0.5), b1);
  if (!ok) return textureLod(u_pano, s, 0.0);
  float d;
  vec3 nx = boostDir(a1, d) - boostDir(a0, d);
  vec3 ny = boostDir(b1, d) - boostDir(b0, d);
  vec3 gx = sourceDerivative(m, nx), gy = sourceDerivative(m, ny);
  if (RELCAM_FILTER == 2) return textureGrad(u_pano, s, gx * u_lod_scale, gy * u_lod_scale);
  return footprint(s, gx, gy);
}

void main() {
  vec2 p = vec2(gl_FragCoord.x, u_flip > 0.5 ? gl_FragCoord.y : u_size.y - gl_FragCoord.y);
  if (RELCAM_FILTER == 4) {
    vec4 sum = vec4(0.0);
    vec2 corner = floor(p);
    for (int j = 0; j < RELCAM_SS; ++j) {
      for (int i = 0; i < RELCAM_SS; ++i) {
        vec2 q = corner + (vec2(i, j) + 0.5) / float(RELCAM_SS);
        vec3 v;
        bool inside = cameraDir(q, v);
        Mapped m = mapView(v);
        // Sample unconditionally and select: a texture fetch under a divergent branch is slow
        // on llvmpipe.
        vec4 c = shifted(textureLod(u_pano, normalize(m.S), 0.0), m.lnr);
        sum += inside && m.ok ? c : u_no_source;
      }
    }
    o_color = sum / float(RELCAM_SS * RELCAM_SS);
    return;
  }
  o_color = shade(p);
}
)glsl";

}  // namespace relcam::render::detail
