#include "cli_cluster.h"

#include <fmt/format.h>
#include <fmt/ostream.h>

#include <chrono>
#include <filesystem>
#include <memory>
#include <ostream>
#include <thread>

#include "data_dirs.h"
#include "relcam/daemon/cluster.h"
#include "relcam/daemon/job.h"
#include "relcam/daemon/paths.h"

namespace relcam::cli {

namespace fs = std::filesystem;
namespace cl = relcam::daemon::cluster;

namespace {

struct ClusterCliOptions {
  std::string job_file, out_dir, target, partition, time_limit, relcam;
  std::vector<std::string> roots, sbatch_args;
  int frames_per_task = 20, cpus_per_task = 1, attempts = 3;
  int task = -1, attempt = 1;
  bool json = false, wait = false;
  double timeout_s = 0.0, interval_s = 2.0;
};

/// Exit status for a stage's error: 2 where running it again cannot help (a bad or changed
/// job, a bad argument), 1 otherwise. The render script retries only the second kind.
int stageStatus(const Error& e) {
  return e.code == ErrorCode::kParse || e.code == ErrorCode::kInvalidArgument ||
                 e.code == ErrorCode::kCorrupt
             ? 2
             : 1;
}

/// An output directory, or a job name whose output directory is out/NAME.
fs::path resolveTarget(const std::string& t) {
  if (fs::exists(cl::clusterDir(t) / "cluster.json")) return t;
  if (daemon::validJobName(t) && fs::exists(cl::clusterDir(fs::path("out") / t) / "cluster.json")) {
    return fs::path("out") / t;
  }
  return t;
}

int waitFor(const fs::path& dir, const ClusterCliOptions& o, std::ostream& out, std::ostream& err) {
  const auto t0 = std::chrono::steady_clock::now();
  std::string last;
  for (;;) {
    auto s = cl::status(dir, cl::systemRunner());
    if (!s) {
      fmt::print(err, "relcam cluster: {}\n", s.error().describe());
      return 1;
    }
    const std::string line = fmt::format(
        "relcam cluster: {} {} {}/{} frames{}", s->state.job_name, s->phase, s->frames_done,
        s->state.frames, s->eta_s > 0 ? fmt::format(", about {:.0f} s left", s->eta_s) : "");
    if (line != last) {
      fmt::print(err, "{}\n", line);
      err.flush();
      last = line;
    }
    if (s->ended()) {
      if (o.json) {
        fmt::print(out, "{}\n", s->toJson().dump(2));
      } else {
        fmt::print(out, "{}", s->describe());
      }
      return s->phase == "done" ? 0 : 1;
    }
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (o.timeout_s > 0 && elapsed > o.timeout_s) {
      fmt::print(err, "relcam cluster: still {} after {:.0f} s\n", s->phase, elapsed);
      return 1;
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(std::max(0.05, o.interval_s)));
  }
}

int runSubmit(const ClusterCliOptions& o, std::ostream& out, std::ostream& err) {
  daemon::Roots roots;
  roots.inputs.push_back(fs::absolute(o.job_file).parent_path());
  roots.inputs.push_back(detail::dataDirs().data);
  for (const auto& r : o.roots) roots.inputs.push_back(fs::absolute(r));
  auto resolved = roots.resolved();
  if (!resolved) {
    fmt::print(err, "relcam cluster submit: {}\n", resolved.error().describe());
    return 2;
  }
  cl::SubmitOptions so;
  so.job_file = o.job_file;
  so.roots = resolved->inputs;
  so.partition = o.partition;
  so.frames_per_task = o.frames_per_task;
  so.cpus_per_task = o.cpus_per_task;
  so.attempts = o.attempts;
  so.time_limit = o.time_limit;
  so.relcam = o.relcam;
  so.sbatch_args = o.sbatch_args;
  if (o.out_dir.empty()) {
    auto job = daemon::loadJob(o.job_file, *resolved, daemon::JobLimits{});
    if (!job) {
      fmt::print(err, "relcam cluster submit: {}\n", job.error().describe());
      return 2;
    }
    so.out_dir = fs::path("out") / job->name;
  } else {
    so.out_dir = o.out_dir;
  }
  auto st = cl::submit(so, cl::systemRunner(),
                       [&](std::string_view m) { fmt::print(err, "relcam cluster: {}\n", m); });
  if (!st) {
    fmt::print(err, "relcam cluster submit: {}\n", st.error().describe());
    return st.error().code == ErrorCode::kIo ? 1 : 2;
  }
  fmt::print(out, "{}\n", fs::absolute(so.out_dir).lexically_normal().string());
  out.flush();
  return o.wait ? waitFor(fs::absolute(so.out_dir), o, out, err) : 0;
}

int runStatus(const ClusterCliOptions& o, std::ostream& out, std::ostream& err) {
  const fs::path dir = resolveTarget(o.target);
  if (o.wait) return waitFor(dir, o, out, err);
  auto s = cl::status(dir, cl::systemRunner());
  if (!s) {
    fmt::print(err, "relcam cluster status: {}\n", s.error().describe());
    return 2;
  }
  if (o.json) {
    fmt::print(out, "{}\n", s->toJson().dump(2));
  } else {
    fmt::print(out, "{}", s->describe());
  }
  return 0;
}

int runCancel(const ClusterCliOptions& o, std::ostream& out, std::ostream& err) {
  const fs::path dir = resolveTarget(o.target);
  if (auto ok = cl::cancel(dir, cl::systemRunner()); !ok) {
    fmt::print(err, "relcam cluster cancel: {}\n", ok.error().describe());
    return ok.error().code == ErrorCode::kIo ? 1 : 2;
  }
  fmt::print(out, "cancelled {} (frames on disk stay)\n", dir.string());
  return 0;
}

int runStage(const std::string& stage, const ClusterCliOptions& o, std::ostream& out,
             std::ostream& err) {
  auto log = [&](std::string_view m) {
    fmt::print(err, "relcam cluster {}: {}\n", stage, m);
    err.flush();
  };
  const fs::path dir = o.target;
  if (stage == "prepare") {
    auto r = cl::prepare(dir, log);
    if (!r) {
      log(r.error().describe());
      return stageStatus(r.error());
    }
  } else if (stage == "task") {
    auto r = cl::runTask(dir, o.task, o.attempt, log);
    if (!r) {
      log(r.error().describe());
      return stageStatus(r.error());
    }
  } else {
    auto r = cl::finish(dir, log);
    if (!r) {
      log(r.error().describe());
      return stageStatus(r.error());
    }
    fmt::print(out, "{}\n", (dir / "result.json").string());
  }
  return 0;
}

}  // namespace

std::function<std::optional<int>()> addClusterCommands(CLI::App& app, std::ostream& out,
                                                       std::ostream& err) {
  auto o = std::make_shared<ClusterCliOptions>();
  CLI::App* cluster = app.add_subcommand(
      "cluster",
      "Render a job's frames on a Slurm cluster (docs/cluster.md): a preparation job builds "
      "the sequence's aberration tables once, an array job renders frame ranges (frames on "
      "disk are skipped, so a re-run task costs only its frames in flight), a final job "
      "checks every frame and encodes the movie. OUT must be on storage every node sees.");
  cluster->require_subcommand(1);
  CLI::App* submit = cluster->add_subcommand(
      "submit", "Write the batch scripts into OUT/.cluster/ and sbatch them. Prints OUT.");
  submit->add_option("JOB", o->job_file, "job file (YAML, docs/jobs.md)")->required();
  submit->add_option("--out", o->out_dir, "output directory on shared storage (default out/NAME)");
  submit->add_option("--partition,-p", o->partition, "Slurm partition (default: the cluster's)");
  submit->add_option("--frames-per-task,-n", o->frames_per_task, "frames per array task")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  submit->add_option("--cpus-per-task", o->cpus_per_task, "CPUs per task (rasterizer threads)")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  submit
      ->add_option("--attempts", o->attempts,
                   "attempts per array task after a crash, before it fails")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  submit->add_option("--time", o->time_limit, "sbatch --time per job (default: the partition's)");
  submit->add_option("--relcam", o->relcam, "the relcam program on the nodes (default: this one)");
  submit->add_option("--root", o->roots, "another directory the job may read from");
  submit->add_option("--sbatch-arg", o->sbatch_args, "an extra sbatch argument (repeatable)");
  submit->add_flag("--wait", o->wait, "wait until the job ends; exit 0 if done");
  submit->add_option("--timeout", o->timeout_s, "with --wait: give up after this many seconds");
  submit->add_option("--interval", o->interval_s, "with --wait: seconds between polls")
      ->capture_default_str();
  CLI::App* status = cluster->add_subcommand(
      "status",
      "Per-task Slurm state (sacct, or scontrol without accounting storage), frames on disk "
      "and the estimated time left.");
  status->add_option("OUT", o->target, "output directory, or job name (out/NAME)")->required();
  status->add_flag("--json", o->json, "machine-readable output");
  status->add_flag("--wait", o->wait, "wait until the job ends; exit 0 if done, 1 otherwise");
  status->add_option("--timeout", o->timeout_s, "with --wait: give up after this many seconds");
  status->add_option("--interval", o->interval_s, "with --wait: seconds between polls")
      ->capture_default_str();
  CLI::App* cancel = cluster->add_subcommand("cancel", "scancel the job's Slurm jobs.");
  cancel->add_option("OUT", o->target, "output directory, or job name (out/NAME)")->required();
  // The stages the batch scripts run.
  CLI::App* prep = cluster->add_subcommand("prepare", "(batch script) build the tables");
  prep->add_option("OUT", o->target, "output directory")->required();
  CLI::App* task = cluster->add_subcommand("task", "(batch script) render one task's frames");
  task->add_option("OUT", o->target, "output directory")->required();
  task->add_option("--task", o->task, "array task index")->required();
  task->add_option("--attempt", o->attempt, "attempt number (for the progress file)");
  CLI::App* fin = cluster->add_subcommand("finish", "(batch script) check frames, encode movie");
  fin->add_option("OUT", o->target, "output directory")->required();
  for (CLI::App* c : {prep, task, fin}) c->group("Batch-script stages");
  return [=, &out, &err]() -> std::optional<int> {
    if (submit->parsed()) return runSubmit(*o, out, err);
    if (status->parsed()) return runStatus(*o, out, err);
    if (cancel->parsed()) return runCancel(*o, out, err);
    if (prep->parsed()) return runStage("prepare", *o, out, err);
    if (task->parsed()) return runStage("task", *o, out, err);
    if (fin->parsed()) return runStage("finish", *o, out, err);
    return std::nullopt;
  };
}

}  // namespace relcam::cli
