#include "cli_jobs.h"

#include <fmt/format.h>
#include <fmt/ostream.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <ostream>
#include <thread>

#include "data_dirs.h"
#include "relcam/common/atomic_file.h"
#include "relcam/daemon/cache.h"
#include "relcam/daemon/config.h"
#include "relcam/daemon/runner.h"
#include "relcam/daemon/spool.h"

namespace relcam::cli {

namespace fs = std::filesystem;
using namespace relcam::daemon;

namespace {

struct JobCliOptions {
  std::string config, state_dir;
  std::string job_file, job, out_dir, cache_dir;
  std::vector<std::string> roots;
  bool json = false, wait = false, quiet = false;
  double timeout_s = 0.0;
  long long cache_max_mb = 10240;  ///< relcam run: the cache's budget (0: no limit)
};

/// The daemon's configuration as the client sees it: --config, $RELCAM_CONFIG, or
/// /etc/relcam/relcamd.yaml when present, else the defaults; --state-dir overrides.
Expected<DaemonConfig> clientConfig(const JobCliOptions& o) {
  std::string path = o.config;
  if (path.empty()) {
    if (const char* env = std::getenv("RELCAM_CONFIG"); env && *env) path = env;
  }
  if (path.empty() && fs::exists("/etc/relcam/relcamd.yaml")) path = "/etc/relcam/relcamd.yaml";
  DaemonConfig c = DaemonConfig::defaults();
  if (!path.empty()) {
    auto loaded = loadDaemonConfig(path);
    if (!loaded) return std::unexpected(loaded.error());
    c = std::move(*loaded);
  }
  if (!o.state_dir.empty()) {
    c.state_dir = o.state_dir;
    if (path.empty()) c.roots.output = c.state_dir / "output";
  }
  return c;
}

std::string bar(double fraction, int width = 30) {
  const int n = std::clamp(int(fraction * width + 0.5), 0, width);
  return "[" + std::string(std::size_t(n), '#') + std::string(std::size_t(width - n), '.') + "]";
}

bool isTerminal(std::ostream& s) {
  // Only the process's own stderr/stdout can be terminals; string streams in tests are not.
  return (&s == &std::cerr && ::isatty(2)) || (&s == &std::cout && ::isatty(1));
}

nlohmann::json entryJson(const Spool& spool, const SpoolEntry& e) {
  nlohmann::json j = {{"id", e.id}, {"status", std::string(jobPlaceName(e.place))}};
  if (auto st = readState(spool.stateFile(e.id))) {
    for (const char* k : {"stage", "frames_done", "frames_total", "fraction", "updated_utc",
                          "output_dir", "error"}) {
      if (st->contains(k)) j[k] = (*st)[k];
    }
    if (e.place == JobPlace::kCur && st->value("status", "") == "interrupted") {
      j["status"] = "interrupted";
    }
  }
  if (e.place == JobPlace::kDone || e.place == JobPlace::kFailed) {
    if (auto text = readFile(spool.resultFile(e), 1u << 20)) {
      auto r = nlohmann::json::parse(*text, nullptr, false);
      if (!r.is_discarded()) {
        j["status"] = r.value("status", j["status"].get<std::string>());
        if (r.contains("error")) j["error"] = r["error"];
        if (r.contains("outputs")) j["outputs"] = r["outputs"];
      }
    }
  }
  return j;
}

std::string describeEntry(const nlohmann::json& j) {
  const std::string status = j.value("status", "?");
  std::string line = fmt::format("{:<44} {:<11}", j.value("id", ""), status);
  if (j.contains("frames_total")) {
    line += fmt::format(" {} {:3.0f}% {}/{} {}", bar(j.value("fraction", 0.0), 20),
                        100.0 * j.value("fraction", 0.0), j.value("frames_done", 0),
                        j.value("frames_total", 0), j.value("stage", ""));
  }
  if (j.contains("error")) {
    const auto& e = j["error"];
    line += "  error: " + (e.is_object() ? e.value("message", "") : e.get<std::string>());
  }
  return line;
}

int runSubmit(const JobCliOptions& o, std::ostream& out, std::ostream& err) {
  auto cfg = clientConfig(o);
  if (!cfg) {
    fmt::print(err, "relcam submit: {}\n", cfg.error().describe());
    return 2;
  }
  Roots inputs = cfg->roots;
  inputs.output.clear();  // created by relcamd; a job names no output path
  auto roots = inputs.resolved();
  if (!roots) {
    fmt::print(err, "relcam submit: {}\n", roots.error().describe());
    return 2;
  }
  // Validate here with the daemon's own roots and limits, so a bad job never reaches the spool.
  auto job = loadJob(o.job_file, *roots, cfg->limits);
  if (!job) {
    fmt::print(err, "relcam submit: {}\n", job.error().describe());
    return 2;
  }
  auto spool = Spool::open(cfg->state_dir, false);
  if (!spool) {
    fmt::print(err, "relcam submit: {}\n", spool.error().describe());
    return 1;
  }
  auto text = readFile(o.job_file, 256u << 10);
  if (!text) {
    fmt::print(err, "relcam submit: {}\n", text.error().describe());
    return 1;
  }
  auto id = spool->submit(*text, job->name);
  if (!id) {
    fmt::print(err, "relcam submit: {}\n", id.error().describe());
    return 1;
  }
  fmt::print(out, "{}\n", *id);
  return 0;
}

int runList(const JobCliOptions& o, std::ostream& out, std::ostream& err) {
  auto cfg = clientConfig(o);
  if (!cfg) {
    fmt::print(err, "relcam list: {}\n", cfg.error().describe());
    return 2;
  }
  auto spool = Spool::open(cfg->state_dir, false);
  if (!spool) {
    fmt::print(err, "relcam list: {}\n", spool.error().describe());
    return 1;
  }
  nlohmann::json all = nlohmann::json::array();
  for (const auto& e : spool->list()) all.push_back(entryJson(*spool, e));
  if (o.json) {
    fmt::print(out, "{}\n", all.dump(2));
  } else {
    for (const auto& j : all) fmt::print(out, "{}\n", describeEntry(j));
    if (all.empty()) fmt::print(out, "no jobs\n");
  }
  return 0;
}

int runStatus(const JobCliOptions& o, std::ostream& out, std::ostream& err) {
  if (o.job.empty()) return runList(o, out, err);
  auto cfg = clientConfig(o);
  if (!cfg) {
    fmt::print(err, "relcam status: {}\n", cfg.error().describe());
    return 2;
  }
  auto spool = Spool::open(cfg->state_dir, false);
  if (!spool) {
    fmt::print(err, "relcam status: {}\n", spool.error().describe());
    return 1;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const bool tty = isTerminal(out) && !o.json;
  while (true) {
    auto e = spool->find(o.job);
    if (!e) {
      fmt::print(err, "relcam status: no job '{}' (or the name is ambiguous)\n", o.job);
      return 2;
    }
    const auto j = entryJson(*spool, *e);
    const std::string status = j.value("status", "");
    const bool final = status == "done" || status == "failed" || status == "cancelled";
    if (!o.wait || final) {
      if (tty) fmt::print(out, "\r");
      fmt::print(out, "{}\n", o.json ? j.dump(2) : describeEntry(j));
      if (!o.wait) return 0;
      return status == "done" ? 0 : 1;
    }
    if (o.timeout_s > 0 &&
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() >
            o.timeout_s) {
      fmt::print(err, "relcam status: timed out waiting for {} ({})\n", e->id, status);
      return 1;
    }
    if (tty) {
      fmt::print(out, "\r{}", describeEntry(j));
      out.flush();
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
}

int runCancel(const JobCliOptions& o, std::ostream& out, std::ostream& err) {
  auto cfg = clientConfig(o);
  if (!cfg) {
    fmt::print(err, "relcam cancel: {}\n", cfg.error().describe());
    return 2;
  }
  auto spool = Spool::open(cfg->state_dir, false);
  if (!spool) {
    fmt::print(err, "relcam cancel: {}\n", spool.error().describe());
    return 1;
  }
  auto e = spool->find(o.job);
  if (!e) {
    fmt::print(err, "relcam cancel: no job '{}' (or the name is ambiguous)\n", o.job);
    return 2;
  }
  if (e->place == JobPlace::kDone || e->place == JobPlace::kFailed) {
    fmt::print(err, "relcam cancel: {} has already ended ({})\n", e->id, jobPlaceName(e->place));
    return 1;
  }
  if (auto ok = spool->requestCancel(e->id); !ok) {
    fmt::print(err, "relcam cancel: {}\n", ok.error().describe());
    return 1;
  }
  fmt::print(out, "cancel requested: {}\n", e->id);
  return 0;
}

int runLogs(const JobCliOptions& o, std::ostream& out, std::ostream& err) {
  auto cfg = clientConfig(o);
  if (!cfg) {
    fmt::print(err, "relcam logs: {}\n", cfg.error().describe());
    return 2;
  }
  auto spool = Spool::open(cfg->state_dir, false);
  if (!spool) {
    fmt::print(err, "relcam logs: {}\n", spool.error().describe());
    return 1;
  }
  auto e = spool->find(o.job);
  if (!e) {
    fmt::print(err, "relcam logs: no job '{}' (or the name is ambiguous)\n", o.job);
    return 2;
  }
  auto text = readFile(spool->logFile(e->id), 64u << 20);
  if (!text) {
    fmt::print(err, "relcam logs: no log for {} yet\n", e->id);
    return 1;
  }
  out << *text;
  return 0;
}

int runForeground(const JobCliOptions& o, std::ostream& out, std::ostream& err) {
  Roots roots;
  roots.inputs.push_back(fs::absolute(o.job_file).parent_path());
  roots.inputs.push_back(detail::dataDirs().data);
  if (detail::dataDirs().config != detail::dataDirs().data) {
    roots.inputs.push_back(detail::dataDirs().config);
  }  // rig configurations and their calibrations
  for (const auto& r : o.roots) roots.inputs.push_back(r);
  auto resolved = roots.resolved();
  if (!resolved) {
    fmt::print(err, "relcam run: {}\n", resolved.error().describe());
    return 2;
  }
  auto job = loadJob(o.job_file, *resolved, JobLimits{});
  if (!job) {
    fmt::print(err, "relcam run: {}\n", job.error().describe());
    return 2;
  }
  RunOptions ro;
  ro.out_dir = o.out_dir.empty() ? fs::path("out") / job->name : fs::path(o.out_dir);
  if (!o.cache_dir.empty()) {
    ro.table_cache = o.cache_dir;
    ro.panorama_cache = fs::path(o.cache_dir) / "panoramas";
  } else if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg && *xdg) {
    ro.table_cache = fs::path(xdg) / "relcam/tables";
    ro.panorama_cache = fs::path(xdg) / "relcam/panoramas";
  } else if (const char* home = std::getenv("HOME"); home && *home) {
    ro.table_cache = fs::path(home) / ".cache/relcam/tables";
    ro.panorama_cache = fs::path(home) / ".cache/relcam/panoramas";
  }
  const bool tty = isTerminal(err);
  ro.progress = [&](const Progress& p) {
    if (o.quiet) return;
    const std::string line =
        fmt::format("relcam run: {} {} {:3.0f}% {} {}/{}", job->name, bar(p.fraction),
                    100.0 * p.fraction, p.stage, p.frames_done, p.frames_total);
    if (tty) {
      fmt::print(err, "\r{}", line);
      if (p.stage == "done") fmt::print(err, "\n");
    } else if (p.stage != "frames" || p.frames_done == p.frames_total ||
               p.frames_done % std::max(1, p.frames_total / 10) == 0) {
      fmt::print(err, "{}\n", line);
    }
    err.flush();
  };
  ro.log = [&](std::string_view m) {
    if (!o.quiet) fmt::print(err, "{}relcam run: {}\n", tty ? "\n" : "", m);
  };
  auto r = runJob(*job, ro);
  // The cache back within its budget, whether the job succeeded or not (relcamd's rule).
  if (o.cache_max_mb > 0 && !ro.table_cache.empty()) {
    const std::uintmax_t budget = std::uintmax_t(o.cache_max_mb) << 20;
    const CachePruneResult pr = pruneCache(ro.table_cache, ro.panorama_cache, budget);
    for (const std::string& e : pr.errors) ro.log(fmt::format("cache: cannot remove {}", e));
    if (const std::string line = describePrune(pr, budget); !line.empty()) ro.log(line);
  }
  if (!r) {
    fmt::print(err, "{}relcam run: {}\n", tty ? "\n" : "", r.error().describe());
    return 1;
  }
  nlohmann::json result = {{"status", "done"},
                           {"job", nlohmann::json::parse(describeJob(*job))},
                           {"figures", r->toJson()},
                           {"outputs", r->outputs}};
  if (auto ok = writeFileAtomic(ro.out_dir / "result.json", result.dump(2) + "\n"); !ok) {
    fmt::print(err, "relcam run: {}\n", ok.error().describe());
    return 1;
  }
  if (!o.quiet) {
    fmt::print(
        err,
        "relcam run: {} frames in {:.1f} s (render {:.1f} s, tables {:.2f} s: {} built, {} "
        "cached{}{}{})\n",
        r->frames_done, r->total_ms / 1e3, r->render_ms / 1e3, r->table_ms / 1e3, r->tables_built,
        r->tables_loaded,
        r->tables_interpolated > 0 ? fmt::format(", {} interpolated", r->tables_interpolated) : "",
        r->movie_ms > 0 ? fmt::format(", movie {:.1f} s", r->movie_ms / 1e3) : "",
        r->resumed_from > 0 ? fmt::format(", resumed at frame {}", r->resumed_from) : "");
  }
  fmt::print(out, "{}\n", ro.out_dir.string());
  return 0;
}

}  // namespace

std::function<std::optional<int>()> addJobCommands(CLI::App& app, std::ostream& out,
                                                   std::ostream& err) {
  auto o = std::make_shared<JobCliOptions>();
  auto daemonOptions = [o](CLI::App* c) {
    c->add_option("--config", o->config,
                  "relcamd.yaml (default: $RELCAM_CONFIG, else /etc/relcam/relcamd.yaml if "
                  "present)");
    c->add_option("--state-dir", o->state_dir,
                  "the daemon's state directory (default from the configuration, "
                  "$STATE_DIRECTORY, or /var/lib/relcamd)");
  };
  CLI::App* submit = app.add_subcommand(
      "submit",
      "Validate a job file (docs/jobs.md) against the daemon's roots and limits, then "
      "spool it atomically for relcamd. Prints the job id.");
  submit->add_option("JOB", o->job_file, "job file (YAML)")->required();
  daemonOptions(submit);
  CLI::App* list = app.add_subcommand("list", "The daemon's jobs, oldest first, with progress.");
  list->add_flag("--json", o->json, "machine-readable output");
  daemonOptions(list);
  CLI::App* status = app.add_subcommand(
      "status",
      "A job's status and progress (all jobs without JOB). JOB: id, unique id prefix, "
      "or job name.");
  status->add_option("JOB", o->job, "job id, prefix or name");
  status->add_flag("--json", o->json, "machine-readable output");
  status->add_flag("--wait", o->wait,
                   "wait until the job ends; exit 0 if done, 1 if it failed or was cancelled");
  status->add_option("--timeout", o->timeout_s, "with --wait: give up after this many seconds");
  daemonOptions(status);
  CLI::App* cancel = app.add_subcommand(
      "cancel", "Cancel a queued job, or a running one after its current frame.");
  cancel->add_option("JOB", o->job, "job id, prefix or name")->required();
  daemonOptions(cancel);
  CLI::App* logs = app.add_subcommand("logs", "Print a job's log.");
  logs->add_option("JOB", o->job, "job id, prefix or name")->required();
  daemonOptions(logs);
  CLI::App* run = app.add_subcommand(
      "run",
      "Run a job file in the foreground, without the daemon: the same pipeline and "
      "checkpoints (run it again after an interruption and it resumes). Paths in the job "
      "are confined to the job file's directory, relcam's data and config directories and --root.");
  run->add_option("JOB", o->job_file, "job file (YAML)")->required();
  run->add_option("--out", o->out_dir, "output directory (default out/NAME)");
  run->add_option("--root", o->roots, "another directory the job may read from");
  run->add_option("--cache", o->cache_dir,
                  "aberration table cache, with stitched panoramas in DIR/panoramas (default "
                  "$XDG_CACHE_HOME/relcam/tables and .../panoramas, or under ~/.cache/relcam)");
  run->add_option("--cache-max-mb", o->cache_max_mb,
                  "after the job, remove the cache's least recently used tables and panoramas "
                  "until it holds at most this many MB (0: no limit)")
      ->check(CLI::Range(0LL, 1LL << 30))
      ->capture_default_str();
  run->add_flag("--quiet", o->quiet, "no progress lines");
  return [=, &out, &err]() -> std::optional<int> {
    if (submit->parsed()) return runSubmit(*o, out, err);
    if (list->parsed()) return runList(*o, out, err);
    if (status->parsed()) return runStatus(*o, out, err);
    if (cancel->parsed()) return runCancel(*o, out, err);
    if (logs->parsed()) return runLogs(*o, out, err);
    if (run->parsed()) return runForeground(*o, out, err);
    return std::nullopt;
  };
}

}  // namespace relcam::cli
