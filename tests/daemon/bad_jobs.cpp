#include "bad_jobs.h"

#include <fmt/format.h>

#include <map>
#include <utility>

namespace relcam::test {

namespace {

/// The good job with the value of the first `key:` line (least indented first) replaced.
std::string withValue(const std::string& key, const std::string& value) {
  std::string t = "\n" + goodJobText();
  // Keys are unique up to indentation in the good job; find the indented one.
  std::size_t pos = std::string::npos;
  for (const std::string indent : {"", "  ", "    "}) {
    pos = t.find("\n" + indent + key + ":");
    if (pos != std::string::npos) {
      pos += 1 + indent.size() + key.size() + 1;
      break;
    }
  }
  if (pos == std::string::npos) return t + "\n# key not found: " + key + "\n";
  const std::size_t eol = t.find('\n', pos);
  return t.substr(1, pos - 1) + " " + value + t.substr(eol);
}

}  // namespace

std::string goodJobText() {
  return R"(version: 1
name: probe
priority: 0
panorama: pano.exr
render:
  metric:
    kind: schwarzschild
    r_obs: 6
    integrator: auto
  axis:
    yaw: 180
    pitch: 0
  camera:
    projection: pinhole
    width: 64
    height: 36
    fov_deg: 90
    yaw: 0
    pitch: 0
    roll: 0
  filter: bilinear
  budget_px: 0.05
  doppler: false
  searchlight: true
  backend: gl
  samples: 2
sequence:
  frames: 4
  fps: 24
  keyframes:
    r_obs: [[0, 6], [1, 4]]
outputs:
  png: true
  exr: false
  movie: false
  exposure: 0
  tone_map: clamp
)";
}

std::vector<BadJob> badJobs(const std::string& root) {
  std::vector<BadJob> out;
  auto add = [&](std::string name, std::string text, std::string expect) {
    out.push_back({std::move(name), std::move(text), std::move(expect)});
  };

  // 1. Every field with values of the wrong type or out of range.
  const std::vector<std::string> not_numbers = {"nan",    ".nan",   ".inf", "-.inf", "1e309", "abc",
                                                "[1, 2]", "{x: 1}", "0x10", "1,5",   "true"};
  const std::vector<std::pair<std::string, std::vector<std::string>>> numeric = {
      {"r_obs", {"1.5", "2", "-6", "1e13"}},
      {"width", {"0", "-64", "100000", "1e9", "64.5", "9999999999999999999999"}},
      {"height", {"0", "-1", "50000", "3.5"}},
      {"fov_deg", {"0", "-10", "180", "1e6"}},
      {"budget_px", {"0", "-0.1", "11", "1e-9"}},
      {"samples", {"0", "9", "-2", "2.5"}},
      {"frames", {"0", "-1", "1000000000", "1e9", "2.5"}},
      {"fps", {"0", "0.5", "241", "-30"}},
      {"exposure", {"31", "-31", "1e100"}},
      {"priority", {"101", "-101", "1e3", "0.5"}},
  };
  const std::map<std::string, std::string> field_of = {
      {"r_obs", "render.metric.r_obs"},   {"width", "render.camera.width"},
      {"height", "render.camera.height"}, {"fov_deg", "render.camera.fov_deg"},
      {"budget_px", "render.budget_px"},  {"samples", "render.samples"},
      {"frames", "sequence.frames"},      {"fps", "sequence.fps"},
      {"exposure", "outputs.exposure"},   {"priority", "priority"}};
  for (const auto& [key, bad] : numeric) {
    const std::string field = field_of.at(key);
    // r_obs inside the horizon is caught by the metric's own check, which names the metric.
    const std::string expect = key == "r_obs" ? "render.metric" : field;
    int i = 0;
    for (const auto& v : bad) add(fmt::format("range-{}-{}", key, i++), withValue(key, v), expect);
    for (const auto& v : not_numbers) {
      add(fmt::format("type-{}-{}", key, i++), withValue(key, v), field);
    }
  }
  const std::vector<std::pair<std::string, std::string>> booleans = {
      {"doppler", "render.doppler"},
      {"searchlight", "render.searchlight"},
      {"png", "outputs.png"},
      {"exr", "outputs.exr"},
      {"movie", "outputs.movie"}};
  for (const auto& [key, field] : booleans) {
    int i = 0;
    for (const std::string v : {"yes", "1", "on", "TRUE1", "[true]", "{a: b}"}) {
      add(fmt::format("bool-{}-{}", key, i++), withValue(key, v), field);
    }
  }
  const std::vector<std::pair<std::string, std::vector<std::string>>> choices = {
      {"kind", {"kerr-newman", "Schwarzschild", "\"\"", "[schwarzschild]", "rindler"}},
      {"projection", {"orthographic", "PINHOLE", "[pinhole]"}},
      {"filter", {"cubic", "ss0", "ss99", "footprint0", "[bilinear]", "ss"}},
      {"backend", {"vulkan", "GL", "cuda"}},
      {"tone_map", {"filmic", "ACES", "[clamp]"}},
      {"integrator", {"euler", "rk5", "{}"}}};
  const std::map<std::string, std::string> choice_field = {
      {"kind", "render.metric.kind"},   {"projection", "render.camera.projection"},
      {"filter", "render.filter"},      {"backend", "render.backend"},
      {"tone_map", "outputs.tone_map"}, {"integrator", "render.metric.integrator"}};
  for (const auto& [key, bad] : choices) {
    int i = 0;
    for (const auto& v : bad)
      add(fmt::format("choice-{}-{}", key, i++), withValue(key, v), choice_field.at(key));
  }
  for (const std::string v : {"2", "0", "1.0", "\"one\"", "[1]"}) {
    add("version-" + std::to_string(out.size()), withValue("version", v), "version");
  }
  // Angles out of range.
  add("pitch-over", withValue("pitch", "91"), "pitch");
  add("yaw-over", withValue("yaw", "361"), "yaw");
  add("roll-over", withValue("roll", "-400"), "roll");

  // 2. Names and paths: traversal, absolute paths outside the roots, symlinks out.
  for (const std::string v :
       {"../x", "a/b", ".hidden", "\"\"", "x y",
        "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa"}) {
    add("name-" + std::to_string(out.size()), withValue("name", v), "name");
  }
  for (const std::string& v : std::vector<std::string>{
           "../../../../etc/passwd", "../pano.exr", "/etc/passwd", "sub/../../pano.exr",
           "missing.exr", "escape.exr", "/proc/self/environ", "/dev/zero", "\"\"", "[a, b]",
           root + "/../etc/passwd", root + "/../../root/.bashrc", "grid:5", "grid:99999",
           "grid:abc", root, "."}) {
    add("path-" + std::to_string(out.size()), withValue("panorama", v), "panorama");
  }

  // 3. Structure: unknown keys at every level, missing fields, wrong collection kinds.
  const std::string good = goodJobText();
  add("unknown-top", good + "extra: 1\n", "unknown key 'extra'");
  add("unknown-render", withValue("filter", "bilinear\n  shadows: true"), "shadows");
  add("unknown-metric", withValue("integrator", "auto\n    mass: 2"), "mass");
  add("unknown-camera", withValue("roll", "0\n    zoom: 2"), "zoom");
  add("unknown-sequence", withValue("fps", "24\n  loop: true"), "loop");
  add("unknown-outputs", withValue("tone_map", "clamp\n  gif: true"), "gif");
  add("unknown-axis", withValue("pitch", "0\n    roll: 0"), "roll");
  add("missing-version", good.substr(good.find('\n') + 1), "version");
  {
    std::string t = good;
    t.replace(t.find("panorama: pano.exr\n"), 19, "");
    add("missing-panorama", t, "panorama");
  }
  add("missing-render", good.substr(0, good.find("render:")), "render");
  add("missing-kind", withValue("kind", "~"), "kind");
  add("render-scalar", good.substr(0, good.find("render:")) + "render: 5\n", "render");
  add("render-list", good.substr(0, good.find("render:")) + "render: [1, 2]\n", "render");
  add("metric-list", withValue("metric", "[schwarzschild]"), "metric");
  add("root-list", "- version: 1\n", "mapping");
  add("root-scalar", "hello\n", "mapping");
  add("empty", "", "");
  add("camera-scalar", withValue("camera", "wide"), "camera");
  add("no-source-short", withValue("searchlight", "true\n  no_source: [1, 2]"), "no_source");
  add("no-source-nan", withValue("searchlight", "true\n  no_source: [1, .nan, 0]"), "no_source");
  add("boost-missing-beta", withValue("searchlight", "true\n  boost: {yaw: 0}"), "beta");
  add("boost-beta-1", withValue("searchlight", "true\n  boost: {beta: 1}"), "beta");
  add("beta-schwarzschild", withValue("integrator", "auto\n    beta: 0.5"), "beta");
  add("v-schwarzschild", withValue("integrator", "auto\n    v: 2"), "v");
  {
    std::string t = good;
    t.replace(t.find("kind: schwarzschild"), 19, "kind: kerr");
    add("kerr-no-a", t, "render.metric.a");
    std::string u = t;
    u.replace(u.find("    integrator: auto"), 20, "    integrator: auto\n    a: 2");
    add("kerr-a-2", u, "render.metric.a");
  }

  // 4. Keyframes.
  {
    std::string t = good;
    const auto k = t.find("    r_obs: [[0, 6], [1, 4]]");
    auto kf = [&](const std::string& line) {
      std::string u = t;
      u.replace(k, std::string("    r_obs: [[0, 6], [1, 4]]").size(), line);
      return u;
    };
    add("kf-track", kf("    mass: [[0, 1]]"), "unknown track");
    add("kf-decreasing", kf("    r_obs: [[1, 6], [0, 4]]"), "increase");
    add("kf-duplicate-time", kf("    r_obs: [[0, 6], [0, 4]]"), "increase");
    add("kf-t-range", kf("    r_obs: [[0, 6], [1.5, 4]]"), "r_obs");
    add("kf-t-negative", kf("    r_obs: [[-0.1, 6], [1, 4]]"), "r_obs");
    add("kf-horizon", kf("    r_obs: [[0, 6], [1, 1.5]]"), "keyframes");
    add("kf-not-pair", kf("    r_obs: [[0, 6, 7]]"), "[t, value]");
    add("kf-scalar", kf("    r_obs: 6"), "[t, value]");
    add("kf-empty", kf("    r_obs: []"), "[t, value]");
    add("kf-nan", kf("    r_obs: [[0, .nan]]"), "r_obs");
    add("kf-map", kf("    r_obs: {t: 0}"), "[t, value]");
    add("kf-v-on-schwarzschild", kf("    v: [[0, 1], [1, 2]]"), "keyframes");
    add("kf-fov", kf("    fov_deg: [[0, 90], [1, 500]]"), "keyframes");
    std::string many = "    r_obs: [";
    for (int i = 0; i < 1200; ++i) many += fmt::format("{}[{}, 6],", i ? " " : "", i / 1200.0);
    many.back() = ']';
    add("kf-too-many", kf(many), "limit");
    add("kf-one-frame", withValue("frames", "1"), "frames >= 2");
  }

  // 5. Outputs and limits over the whole job.
  add("no-frames-out", withValue("png", "false"), "outputs");
  {
    std::string t = withValue("movie", "true");
    t.replace(t.find("  png: true"), 11, "  png: false");
    t.replace(t.find("  exr: false"), 12, "  exr: true");
    add("movie-without-png", t, "outputs.movie");
  }
  {
    std::string t = withValue("width", "7680");
    t.replace(t.find("height: 36"), 10, "height: 4320");
    t.replace(t.find("frames: 4"), 9, "frames: 100000");
    add("too-many-samples", t, "samples exceed");
  }
  add("ss-over-limit", withValue("filter", "ss12"), "limit");

  // 6. YAML itself: syntax, aliases, tags, documents, duplicates, nesting, bytes.
  add("syntax-unclosed", good + "extra: [1, 2\n", "");
  add("syntax-indent", "version: 1\n  name: x\n", "");
  add("syntax-tab", "version: 1\n\tname: x\n", "");
  add("alias", "version: &v 1\nname: *v\n", "alias");
  add("anchor", "version: 1\nrender: &r {metric: {kind: minkowski, beta: 0.5}}\n", "anchor");
  add("alias-bomb",
      "a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
      "c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]\nversion: 1\n",
      "");
  add("merge-key", "base: &b {version: 1}\n<<: *b\n", "");
  add("tag", "version: !!int 1\n", "tag");
  add("tag-custom", "version: !python/object 1\n", "tag");
  add("two-documents", good + "---\nversion: 1\n", "document");
  add("duplicate-key", "version: 1\nversion: 1\n" + good.substr(good.find('\n') + 1), "duplicate");
  add("duplicate-nested", withValue("width", "64\n    width: 128"), "duplicate");
  add("complex-key", "? [a, b]\n: 1\nversion: 1\n", "");
  {
    std::string deep = "version: 1\nrender: ";
    for (int i = 0; i < 600; ++i) deep += "{a: ";
    deep += "1";
    for (int i = 0; i < 600; ++i) deep += "}";
    add("deep-nesting", deep + "\n", "");
    std::string deep_list = "version: 1\nx: ";
    for (int i = 0; i < 100; ++i) deep_list += "[";
    for (int i = 0; i < 100; ++i) deep_list += "]";
    add("deep-list", deep_list + "\n", "");
  }
  add("nul-byte", std::string("version: 1\nname: a\0b\n", 20), "");
  add("control-byte", "version: 1\nname: \"a\\x01b\"\n", "");
  add("invalid-utf8", "version: 1\nname: \xff\xfe\n", "");
  add("huge-file", good + "# " + std::string(300000, 'x') + "\n", "");
  {
    std::string wide = "version: 1\nlist: [";
    for (int i = 0; i < 60000; ++i) wide += "1,";
    wide += "1]\n";
    add("many-nodes", wide, "");
  }
  add("long-scalar", withValue("name", std::string(10000, 'a')), "");
  add("bom-then-garbage", "\xef\xbb\xbf{{{{\n", "");
  add("only-comment", "# nothing\n", "");
  return out;
}

}  // namespace relcam::test
