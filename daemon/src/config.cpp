#include "relcam/daemon/config.h"

#include <fmt/format.h>

#include <cstdlib>

#include "relcam/common/yaml.h"

namespace relcam::daemon {

namespace fs = std::filesystem;

namespace {
fs::path envOr(const char* name, const fs::path& fallback) {
  // systemd sets these from StateDirectory= and CacheDirectory= (a colon-separated list: the
  // first entry is ours).
  const char* v = std::getenv(name);
  if (v == nullptr || *v == '\0') return fallback;
  std::string s(v);
  return fs::path(s.substr(0, s.find(':')));
}
}  // namespace

DaemonConfig DaemonConfig::defaults() {
  DaemonConfig c;
  c.state_dir = envOr("STATE_DIRECTORY", "/var/lib/relcamd");
  c.cache_dir = envOr("CACHE_DIRECTORY", c.state_dir / "cache");
  c.roots.output = c.state_dir / "output";
  return c;
}

Expected<void> DaemonConfig::prepare() {
  for (const fs::path& d : {state_dir, cache_dir, roots.output}) {
    std::error_code ec;
    fs::create_directories(d, ec);
    if (ec) {
      return fail(ErrorCode::kIo, fmt::format("cannot create {}: {}", d.string(), ec.message()),
                  ec.value());
    }
  }
  auto r = roots.resolved();
  if (!r) return std::unexpected(r.error());
  roots = std::move(*r);
  return {};
}

nlohmann::json limitsToJson(const JobLimits& l) {
  return {{"max_width", l.max_width},
          {"max_height", l.max_height},
          {"max_frames", l.max_frames},
          {"max_total_samples", l.max_total_samples},
          {"max_supersample", l.max_supersample},
          {"max_keys", l.max_keys},
          {"min_budget_px", l.min_budget_px},
          {"max_panorama_bytes", l.max_panorama_bytes},
          {"max_shots", l.max_shots},
          {"max_stitch_width", l.max_stitch_width}};
}

JobLimits limitsFromJson(const nlohmann::json& j) {
  JobLimits l;
  l.max_width = j.value("max_width", l.max_width);
  l.max_height = j.value("max_height", l.max_height);
  l.max_frames = j.value("max_frames", l.max_frames);
  l.max_total_samples = j.value("max_total_samples", l.max_total_samples);
  l.max_supersample = j.value("max_supersample", l.max_supersample);
  l.max_keys = j.value("max_keys", l.max_keys);
  l.min_budget_px = j.value("min_budget_px", l.min_budget_px);
  l.max_panorama_bytes = j.value("max_panorama_bytes", l.max_panorama_bytes);
  l.max_shots = j.value("max_shots", l.max_shots);
  l.max_stitch_width = j.value("max_stitch_width", l.max_stitch_width);
  return l;
}

Expected<DaemonConfig> loadDaemonConfig(const fs::path& path) {
  auto root = yaml::parseFile(path, yaml::Limits{64u << 10, 8, 10000, 4096});
  if (!root) return std::unexpected(root.error());
  auto m = yaml::MapReader::of(*root, "relcamd configuration");
  if (!m) return std::unexpected(m.error());
  DaemonConfig c = DaemonConfig::defaults();
  c.source = path.string();
  const fs::path base = path.parent_path();
  auto dir = [&](std::string_view key, fs::path& out) -> Expected<void> {
    const yaml::Node* n = m->optional(key);
    if (n == nullptr) return {};
    if (!n->isScalar() || n->scalar().empty())
      return std::unexpected(n->error(fmt::format("{}: expected a directory", key)));
    const fs::path p(n->scalar());
    out = p.is_absolute() ? p : base / p;
    return {};
  };
  if (auto ok = dir("state_dir", c.state_dir); !ok) return std::unexpected(ok.error());
  c.cache_dir = envOr("CACHE_DIRECTORY", c.state_dir / "cache");
  c.roots.output = c.state_dir / "output";
  if (auto ok = dir("cache_dir", c.cache_dir); !ok) return std::unexpected(ok.error());
  if (auto ok = dir("output_root", c.roots.output); !ok) return std::unexpected(ok.error());
  if (const yaml::Node* in = m->optional("input_roots")) {
    if (!in->isSequence())
      return std::unexpected(in->error("input_roots: expected a list of directories"));
    for (const yaml::Node& item : in->children()) {
      if (!item.isScalar() || item.scalar().empty())
        return std::unexpected(item.error("input_roots: expected a directory"));
      const fs::path p(item.scalar());
      c.roots.inputs.push_back(p.is_absolute() ? p : base / p);
    }
  }
  auto threads = m->optionalInteger("threads", 0, 0, 256);
  if (!threads) return std::unexpected(threads.error());
  c.threads = int(*threads);
  auto cache_mb = m->optionalInteger("cache_max_mb",
                                     static_cast<long long>(c.cache_max_bytes >> 20), 0, 1LL << 30);
  if (!cache_mb) return std::unexpected(cache_mb.error());
  c.cache_max_bytes = std::uintmax_t(*cache_mb) << 20;
  if (const yaml::Node* ln = m->optional("limits")) {
    auto l = yaml::MapReader::of(*ln, "limits");
    if (!l) return std::unexpected(l.error());
    JobLimits& j = c.limits;
    auto w = l->optionalInteger("max_width", j.max_width, 1, 65536);
    auto h = l->optionalInteger("max_height", j.max_height, 1, 65536);
    auto fr = l->optionalInteger("max_frames", j.max_frames, 1, 10000000);
    auto ss = l->optionalInteger("max_supersample", j.max_supersample, 1, 64);
    auto keys = l->optionalInteger("max_keys", j.max_keys, 1, 100000);
    auto mb = l->optionalInteger("max_panorama_mb",
                                 static_cast<long long>(j.max_panorama_bytes >> 20), 1, 1 << 20);
    auto shots = l->optionalInteger("max_shots", j.max_shots, 1, 100000);
    auto sw = l->optionalInteger("max_stitch_width", j.max_stitch_width, 64, 65536);
    auto ts = l->optional<double>("max_total_samples", j.max_total_samples);
    for (auto* e : {&w, &h, &fr, &ss, &keys, &mb, &shots, &sw}) {
      if (!*e) return std::unexpected(e->error());
    }
    if (!ts) return std::unexpected(ts.error());
    if (!(*ts > 0)) return std::unexpected(l->node().error("limits.max_total_samples must be > 0"));
    if (auto ok = l->finish(); !ok) return std::unexpected(ok.error());
    j.max_width = int(*w);
    j.max_height = int(*h);
    j.max_frames = int(*fr);
    j.max_supersample = int(*ss);
    j.max_keys = int(*keys);
    j.max_shots = int(*shots);
    j.max_stitch_width = int(*sw);
    j.max_panorama_bytes = std::uintmax_t(*mb) << 20;
    j.max_total_samples = *ts;
  }
  if (const yaml::Node* cn = m->optional("cluster")) {
    auto cm = yaml::MapReader::of(*cn, "cluster");
    if (!cm) return std::unexpected(cm.error());
    ClusterConfig& k = c.cluster;
    auto part = cm->optional<std::string>("partition", "");
    auto fpt = cm->optionalInteger("frames_per_task", k.frames_per_task, 1, 1000000);
    auto cpt = cm->optionalInteger("cpus_per_task", k.cpus_per_task, 1, 1024);
    auto att = cm->optionalInteger("attempts", k.attempts, 1, 100);
    auto poll = cm->optional<double>("poll_s", k.poll_s);
    auto exe = cm->optional<std::string>("relcam", "");
    for (auto* e : {&fpt, &cpt, &att}) {
      if (!*e) return std::unexpected(e->error());
    }
    for (auto* e : {&part, &exe}) {
      if (!*e) return std::unexpected(e->error());
    }
    if (!poll) return std::unexpected(poll.error());
    if (!(*poll >= 0.05 && *poll <= 3600)) {
      return std::unexpected(cm->node().error("cluster.poll_s must be within [0.05, 3600]"));
    }
    if (auto ok = cm->finish(); !ok) return std::unexpected(ok.error());
    k.enabled = true;
    k.partition = *part;
    k.frames_per_task = int(*fpt);
    k.cpus_per_task = int(*cpt);
    k.attempts = int(*att);
    k.poll_s = *poll;
    k.relcam = *exe;
  }
  if (auto ok = m->finish(); !ok) return std::unexpected(ok.error());
  return c;
}

}  // namespace relcam::daemon
