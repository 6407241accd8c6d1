#include "relcam/daemon/cluster.h"

#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include "relcam/common/atomic_file.h"
#include "relcam/daemon/paths.h"
#include "relcam/render/image.h"
#include "relcam/render/movie.h"
#include "relcam/render/pipeline.h"

namespace relcam::daemon::cluster {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using nlohmann::json;

namespace {

double nowUnix() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

void say(const std::function<void(std::string_view)>& log, const std::string& m) {
  if (log) log(m);
}

/// A single-quoted shell word.
std::string shellQuote(const std::string& s) {
  std::string q = "'";
  for (char c : s) {
    if (c == '\'') {
      q += "'\\''";
    } else {
      q += c;
    }
  }
  return q + "'";
}

std::string hostName() {
  char buf[256] = {};
  if (gethostname(buf, sizeof buf - 1) != 0) return "?";
  return buf;
}

fs::path statePath(const fs::path& out) { return clusterDir(out) / "cluster.json"; }
fs::path taskPath(const fs::path& out, int i) {
  return clusterDir(out) / "tasks" / fmt::format("{}.json", i);
}

/// Slurm's job id from `sbatch --parsable` ("123" or "123;cluster").
Expected<std::string> parsableId(const ProgramOutput& o, const std::string& what) {
  if (o.status != 0) {
    std::string e = o.err.empty() ? o.out : o.err;
    while (!e.empty() && (e.back() == '\n' || e.back() == ' ')) e.pop_back();
    return fail(ErrorCode::kIo, fmt::format("sbatch {} failed (status {}): {}", what, o.status, e));
  }
  std::string id = o.out.substr(0, o.out.find_first_of(";\n"));
  if (id.empty() ||
      !std::all_of(id.begin(), id.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    return fail(ErrorCode::kParse, fmt::format("sbatch {}: unexpected output '{}'", what, o.out));
  }
  return id;
}

/// The job state's first word (sacct writes "CANCELLED by 0").
std::string firstWord(const std::string& s) { return s.substr(0, s.find(' ')); }

/// Task ids of "3", "2-5", "0,2,4-5", "[3-5%2]".
std::vector<int> expandTaskSpec(std::string spec) {
  std::vector<int> ids;
  std::erase(spec, '[');
  std::erase(spec, ']');
  if (auto pct = spec.find('%'); pct != std::string::npos) spec.resize(pct);
  std::stringstream ss(spec);
  std::string part;
  while (std::getline(ss, part, ',')) {
    try {
      const auto dash = part.find('-');
      const int a = std::stoi(part.substr(0, dash));
      const int b = dash == std::string::npos ? a : std::stoi(part.substr(dash + 1));
      for (int i = a; i <= b && i - a < 1000000; ++i) ids.push_back(i);
    } catch (const std::exception&) {
    }
  }
  return ids;
}

/// Slurm states by job id ("124" for a single job, "124_3" for an array task): from sacct
/// where accounting storage is configured, else from scontrol (which forgets ended jobs after
/// MinJobAge).
std::map<std::string, std::string> slurmStates(const State& st, const Runner& run,
                                               std::string* source) {
  std::map<std::string, std::string> states;
  std::vector<std::string> ids;
  for (const auto& id : {st.prepare_id, st.render_id, st.finish_id}) {
    if (!id.empty()) ids.push_back(id);
  }
  if (ids.empty()) return states;
  auto record = [&](const std::string& jobid, const std::string& state) {
    const auto us = jobid.find('_');
    if (us == std::string::npos) {
      states[jobid] = state;
      return;
    }
    for (int t : expandTaskSpec(jobid.substr(us + 1))) {
      states[fmt::format("{}_{}", jobid.substr(0, us), t)] = state;
    }
  };
  std::string list;
  for (const auto& id : ids) list += (list.empty() ? "" : ",") + id;
  auto sacct = run({"sacct", "-n", "-P", "-X", "-j", list, "-o", "JobID,State"});
  if (sacct && sacct->status == 0) {
    *source = "sacct";
    std::stringstream ss(sacct->out);
    std::string line;
    while (std::getline(ss, line)) {
      const auto bar = line.find('|');
      if (bar == std::string::npos) continue;
      record(line.substr(0, bar), firstWord(line.substr(bar + 1)));
    }
    return states;
  }
  *source = "scontrol";
  for (const auto& id : ids) {
    auto sc = run({"scontrol", "-o", "show", "job", id});
    if (!sc || sc->status != 0) continue;  // unknown to the controller (ended long ago)
    std::stringstream ss(sc->out);
    std::string line;
    while (std::getline(ss, line)) {
      std::map<std::string, std::string> kv;
      std::stringstream ls(line);
      std::string tok;
      while (ls >> tok) {
        const auto eq = tok.find('=');
        if (eq != std::string::npos) kv.emplace(tok.substr(0, eq), tok.substr(eq + 1));
      }
      if (!kv.contains("JobState")) continue;
      if (kv.contains("ArrayTaskId") && kv.contains("ArrayJobId")) {
        record(kv["ArrayJobId"] + "_" + kv["ArrayTaskId"], kv["JobState"]);
      } else if (kv.contains("JobId")) {
        record(kv["JobId"], kv["JobState"]);
      }
    }
  }
  return states;
}

bool isFailure(const std::string& s) {
  static const std::set<std::string> bad = {"FAILED",        "TIMEOUT",   "NODE_FAIL",
                                            "OUT_OF_MEMORY", "BOOT_FAIL", "DEADLINE",
                                            "PREEMPTED",     "REVOKED",   "SPECIAL_EXIT"};
  return bad.contains(s);
}

std::string batchHeader(const SubmitOptions& o, const State& st, const std::string& stage,
                        const std::string& log_name) {
  const fs::path logs = clusterDir(o.out_dir) / "logs";
  std::string h = "#!/bin/sh\n";
  h += fmt::format("# relcam cluster, job {} ({} frames): the {} stage. Written by relcam\n",
                   st.job_name, st.frames, stage);
  h += "# cluster submit; docs/cluster.md. Safe to resubmit: frames on disk are skipped.\n";
  h += fmt::format("#SBATCH --job-name=relcam-{}-{}\n", stage, st.job_name);
  h += fmt::format("#SBATCH --output={}\n", (logs / log_name).string());
  h += fmt::format("#SBATCH --cpus-per-task={}\n", o.cpus_per_task);
  h += "#SBATCH --requeue\n#SBATCH --open-mode=append\n";
  if (!o.partition.empty()) h += fmt::format("#SBATCH --partition={}\n", o.partition);
  if (!o.time_limit.empty()) h += fmt::format("#SBATCH --time={}\n", o.time_limit);
  return h;
}

}  // namespace

Runner systemRunner() {
  return [](const std::vector<std::string>& argv) { return runProgramCapture(argv); };
}

fs::path clusterDir(const fs::path& out_dir) { return out_dir / ".cluster"; }

json State::toJson() const {
  std::vector<std::string> r;
  for (const auto& p : roots) r.push_back(p.string());
  return {{"schema", 1},
          {"job_name", job_name},
          {"job_hash", job_hash},
          {"job_file", job_file.string()},
          {"roots", r},
          {"frames", frames},
          {"frames_per_task", frames_per_task},
          {"tasks", tasks},
          {"frame_files", frame_files},
          {"slurm", {{"prepare", prepare_id}, {"render", render_id}, {"finish", finish_id}}},
          {"submitted_unix", submitted_unix},
          {"relcam", relcam.string()}};
}

Expected<State> State::fromJson(const json& j) {
  try {
    if (j.at("schema").get<int>() != 1) {
      return fail(ErrorCode::kUnsupported, "cluster.json: unknown schema");
    }
    State s;
    s.job_name = j.at("job_name").get<std::string>();
    s.job_hash = j.at("job_hash").get<std::string>();
    s.job_file = j.at("job_file").get<std::string>();
    for (const auto& r : j.at("roots")) s.roots.emplace_back(r.get<std::string>());
    s.frames = j.at("frames").get<int>();
    s.frames_per_task = j.at("frames_per_task").get<int>();
    s.tasks = j.at("tasks").get<int>();
    s.frame_files = j.at("frame_files").get<std::vector<std::string>>();
    s.prepare_id = j.at("slurm").at("prepare").get<std::string>();
    s.render_id = j.at("slurm").at("render").get<std::string>();
    s.finish_id = j.at("slurm").at("finish").get<std::string>();
    s.submitted_unix = j.at("submitted_unix").get<double>();
    s.relcam = j.at("relcam").get<std::string>();
    if (s.frames < 1 || s.frames_per_task < 1 || s.tasks < 1 ||
        s.tasks != (s.frames + s.frames_per_task - 1) / s.frames_per_task) {
      return fail(ErrorCode::kCorrupt, "cluster.json: inconsistent frame split");
    }
    return s;
  } catch (const std::exception& e) {
    return fail(ErrorCode::kCorrupt, fmt::format("cluster.json: {}", e.what()));
  }
}

std::pair<int, int> State::taskRange(int i) const {
  const int b = std::min(frames, i * frames_per_task);
  return {b, std::min(frames, b + frames_per_task)};
}

Expected<State> loadState(const fs::path& out_dir) {
  auto text = readFile(statePath(out_dir), 1u << 20);
  if (!text) {
    return fail(ErrorCode::kIo, fmt::format("{} holds no cluster submission ({} is missing)",
                                            out_dir.string(), statePath(out_dir).string()));
  }
  auto j = json::parse(*text, nullptr, false);
  if (j.is_discarded()) return fail(ErrorCode::kCorrupt, "cluster.json is not JSON");
  return State::fromJson(j);
}

Expected<Job> loadStateJob(const State& st) {
  Roots roots;
  roots.inputs = st.roots;
  auto resolved = roots.resolved();
  if (!resolved) return std::unexpected(resolved.error());
  auto job = loadJob(st.job_file, *resolved, JobLimits{});
  if (!job) return std::unexpected(job.error());
  if (jobHash(*job) != st.job_hash) {
    return fail(ErrorCode::kCorrupt,
                fmt::format("{} has changed since it was submitted (job hash {} != {}); submit "
                            "it again",
                            st.job_file.string(), jobHash(*job), st.job_hash));
  }
  return job;
}

Expected<State> submit(const SubmitOptions& o, const Runner& run,
                       const std::function<void(std::string_view)>& log) {
  if (o.frames_per_task < 1) {
    return fail(ErrorCode::kInvalidArgument, "--frames-per-task must be at least 1");
  }
  if (o.cpus_per_task < 1 || o.attempts < 1) {
    return fail(ErrorCode::kInvalidArgument, "--cpus-per-task and --attempts must be at least 1");
  }
  State st;
  st.job_file = fs::absolute(o.job_file).lexically_normal();
  st.roots = o.roots;
  Roots roots;
  roots.inputs = o.roots;
  auto resolved = roots.resolved();
  if (!resolved) return std::unexpected(resolved.error());
  auto parsed = loadJob(st.job_file, *resolved, JobLimits{});
  if (!parsed) return std::unexpected(parsed.error());
  if (parsed->stitch) {
    // The rig is on one machine, and the stitch is one process: neither splits into frame
    // tasks. Run them there (relcam run / relcamd), then submit a job on its panorama.
    return fail(
        ErrorCode::kUnsupported,
        fmt::format("{}: relcam cluster renders jobs with a 'panorama' only; this job {} "
                    "and stitches. Run it with relcamd or `relcam run` on the rig's "
                    "machine, or submit a job whose panorama is its OUT/panorama.exr",
                    st.job_file.string(), parsed->capture ? "captures" : "reads a capture set"));
  }
  st.job_name = parsed->name;
  st.job_hash = jobHash(*parsed);
  st.frames = parsed->frames;
  if (parsed->outputs.exr) st.frame_files.push_back("exr");
  if (parsed->outputs.png) st.frame_files.push_back("png");
  st.frames_per_task = std::min(o.frames_per_task, st.frames);
  st.tasks = (st.frames + st.frames_per_task - 1) / st.frames_per_task;
  std::error_code ec;
  st.relcam = o.relcam.empty() ? fs::read_symlink("/proc/self/exe", ec) : fs::absolute(o.relcam);
  if (st.relcam.empty()) return fail(ErrorCode::kIo, "cannot find the relcam program's path");

  const fs::path out = fs::absolute(o.out_dir).lexically_normal();
  const fs::path cdir = clusterDir(out);
  if (auto prev = loadState(out); prev) {
    auto s = status(out, run);
    if (s && !s->ended()) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("{} is already being rendered by Slurm jobs {}, {}, {} ({}); "
                              "`relcam cluster cancel {}` first",
                              out.string(), prev->prepare_id, prev->render_id, prev->finish_id,
                              s->phase, out.string()));
    }
  }
  for (const char* d : {"logs", "tasks", "tables"}) {
    fs::create_directories(cdir / d, ec);
    if (ec) {
      return fail(ErrorCode::kIo,
                  fmt::format("cannot create {}: {}", (cdir / d).string(), ec.message()),
                  ec.value());
    }
  }
  for (const auto& e : fs::directory_iterator(cdir / "tasks", ec)) fs::remove(e.path(), ec);
  fs::remove(out / "result.json", ec);

  SubmitOptions so = o;
  so.out_dir = out;
  const std::string relcam = shellQuote(st.relcam.string());
  const std::string dir = shellQuote(out.string());
  const std::string prep_script = batchHeader(so, st, "prepare", "prepare-%j.log") +
                                  fmt::format("exec {} cluster prepare {}\n", relcam, dir);
  const std::string render_script =
      batchHeader(so, st, "render", "render-%A_%a.log") +
      fmt::format(
          "# Retries a crashed task itself (status 2, a bad job, is final); Slurm requeues\n"
          "# the task after a node failure. Either way frames on disk are skipped.\n"
          "attempt=1\n"
          "while :; do\n"
          "  {} cluster task {} --task \"$SLURM_ARRAY_TASK_ID\" --attempt \"$attempt\"\n"
          "  rc=$?\n"
          "  [ \"$rc\" -eq 0 ] && exit 0\n"
          "  [ \"$rc\" -eq 2 ] && exit 2\n"
          "  [ \"$attempt\" -ge {} ] && exit \"$rc\"\n"
          "  echo \"relcam cluster: task $SLURM_ARRAY_TASK_ID attempt $attempt ended with status "
          "$rc; retrying\" >&2\n"
          "  attempt=$((attempt + 1))\n"
          "done\n",
          relcam, dir, o.attempts);
  const std::string finish_script = batchHeader(so, st, "finish", "finish-%j.log") +
                                    fmt::format("exec {} cluster finish {}\n", relcam, dir);
  for (const auto& [name, text] :
       {std::pair{"prepare.sbatch", &prep_script}, std::pair{"render.sbatch", &render_script},
        std::pair{"finish.sbatch", &finish_script}}) {
    if (auto ok = writeFileAtomic(cdir / name, *text); !ok) return std::unexpected(ok.error());
  }

  std::vector<std::string> submitted;
  auto sbatch = [&](std::vector<std::string> args, const std::string& script,
                    const std::string& what) -> Expected<std::string> {
    std::vector<std::string> argv = {"sbatch", "--parsable"};
    argv.insert(argv.end(), o.sbatch_args.begin(), o.sbatch_args.end());
    argv.insert(argv.end(), args.begin(), args.end());
    argv.push_back((cdir / script).string());
    auto r = run(argv);
    if (!r) return std::unexpected(r.error());
    auto id = parsableId(*r, what);
    if (id) submitted.push_back(*id);
    return id;
  };
  auto undo = [&](const Error& e) -> Expected<State> {
    if (!submitted.empty()) {
      std::vector<std::string> argv = {"scancel"};
      argv.insert(argv.end(), submitted.begin(), submitted.end());
      (void)run(argv);
    }
    return std::unexpected(e);
  };
  auto prep = sbatch({}, "prepare.sbatch", "prepare");
  if (!prep) return undo(prep.error());
  auto arr = sbatch({fmt::format("--array=0-{}", st.tasks - 1), "--dependency=afterok:" + *prep,
                     "--kill-on-invalid-dep=yes"},
                    "render.sbatch", "render");
  if (!arr) return undo(arr.error());
  auto fin = sbatch({"--dependency=afterok:" + *arr, "--kill-on-invalid-dep=yes"}, "finish.sbatch",
                    "finish");
  if (!fin) return undo(fin.error());
  st.prepare_id = *prep;
  st.render_id = *arr;
  st.finish_id = *fin;
  st.submitted_unix = nowUnix();
  if (auto ok = writeFileAtomic(statePath(out), st.toJson().dump(2) + "\n"); !ok) {
    return undo(ok.error());
  }
  say(log, fmt::format("submitted {}: prepare {}, render {} ({} tasks of {} frames), finish {}",
                       st.job_name, st.prepare_id, st.render_id, st.tasks, st.frames_per_task,
                       st.finish_id));
  return st;
}

Expected<PrepareResult> prepare(const fs::path& out_dir,
                                const std::function<void(std::string_view)>& log) {
  const auto t0 = Clock::now();
  auto st = loadState(out_dir);
  if (!st) return std::unexpected(st.error());
  auto job = loadStateJob(*st);
  if (!job) return std::unexpected(job.error());
  PrepareResult res;
  if (job->backend != render::Backend::kGl) {
    say(log, "the CPU reference builds its maps per frame: no tables to prepare");
    return res;
  }
  const fs::path tables = clusterDir(out_dir) / "tables";
  // The plan's tables first (each task makes the same plan from them), then each frame's own
  // where the plan does not serve it.
  auto plan = planJobTables(*job, tables);
  if (!plan) return std::unexpected(plan.error());
  res.built += plan->report.built - plan->report.loaded;
  res.loaded += plan->report.loaded;
  res.interpolated = plan->report.interpolated;
  if (plan->report.choice != "single") say(log, "tables: " + plan->report.describe());
  std::set<std::string> seen;
  for (int k = 0; k < job->frames; ++k) {
    auto f = job->frameAt(k);
    if (!f) return std::unexpected(f.error());
    const double budget = render::cameraBudgetRad(f->settings.camera, f->budget_px);
    if (!seen.insert(render::tableCacheName(f->view.metric, f->method, budget)).second) continue;
    if (plan->sweep && plan->sweep->at(f->view.metric, f->method, budget)) {
      ++res.tables;
      continue;
    }
    render::TableReport rep;
    auto t = render::makeGpuTable(f->view.metric, f->method, budget, tables, &rep);
    if (!t) {
      return fail(t.error().code, fmt::format("frame {}: {}", k, t.error().message),
                  t.error().sys_errno);
    }
    ++res.tables;
    if (rep.param_hash.empty()) continue;  // closed form: nothing to build or keep
    (rep.cached ? res.loaded : res.built) += 1;
  }
  res.ms = msSince(t0);
  say(log,
      fmt::format("{} distinct maps for {} frames: {} tables built, {} already there, "
                  "{} mixed from two, {:.1f} s",
                  res.tables, job->frames, res.built, res.loaded, res.interpolated, res.ms / 1e3));
  return res;
}

Expected<RangeResult> runTask(const fs::path& out_dir, int task, int attempt,
                              const std::function<void(std::string_view)>& log) {
  auto st = loadState(out_dir);
  if (!st) return std::unexpected(st.error());
  if (task < 0 || task >= st->tasks) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("task {} is not one of the submission's {} tasks", task, st->tasks));
  }
  auto job = loadStateJob(*st);
  if (!job) return std::unexpected(job.error());
  const auto [begin, end] = st->taskRange(task);
  const double started = nowUnix();
  const auto t0 = Clock::now();
  int done = 0, rendered = 0;
  double render_ms = 0.0;
  auto record = [&](const std::string& state) {
    json j = {{"task", task},
              {"begin", begin},
              {"end", end},
              {"frames_done", done},
              {"rendered", rendered},
              {"attempt", attempt},
              {"pid", int(getpid())},
              {"host", hostName()},
              {"state", state},
              {"started_unix", started},
              {"updated_unix", nowUnix()},
              {"ms_per_frame", rendered > 0 ? render_ms / rendered : 0.0}};
    return writeFileAtomic(taskPath(out_dir, task), j.dump() + "\n");
  };
  for (int k = begin; k < end; ++k) done += frameOnDisk(*job, out_dir, k) ? 1 : 0;
  if (auto ok = record("running"); !ok) return std::unexpected(ok.error());
  say(log, fmt::format("task {} (attempt {}): frames {}..{}, {} already on disk", task, attempt,
                       begin, end - 1, done));
  RunOptions ro;
  ro.out_dir = out_dir;
  ro.table_cache = clusterDir(out_dir) / "tables";
  if (const char* c = std::getenv("SLURM_CPUS_PER_TASK"); c && *c) ro.threads = std::atoi(c);
  done = 0;
  auto last = Clock::now();
  auto r = renderFrameRange(*job, begin, end, ro, [&](int k, bool was_rendered) {
    ++done;
    if (was_rendered) {
      ++rendered;
      render_ms += msSince(last);
      say(log, fmt::format("task {}: frame {} ({}/{})", task, k, done, end - begin));
    }
    last = Clock::now();
    (void)record("running");
  });
  if (!r) {
    (void)record("failed");
    return std::unexpected(r.error());
  }
  if (auto ok = record("done"); !ok) return std::unexpected(ok.error());
  say(log, fmt::format("task {}: {} frames rendered, {} skipped, {:.1f} s", task, r->rendered,
                       r->skipped, msSince(t0) / 1e3));
  return r;
}

Expected<json> finish(const fs::path& out_dir, const std::function<void(std::string_view)>& log) {
  const auto t0 = Clock::now();
  auto st = loadState(out_dir);
  if (!st) return std::unexpected(st.error());
  auto job = loadStateJob(*st);
  if (!job) return std::unexpected(job.error());
  removeStaleTemporaries(out_dir);
  // Every frame must be there with a readable header of the job's size; name the first few
  // that are not. (Frames are renamed into place whole, so the header stands for the file;
  // decoding 10,000 4K frames would make this serial stage the bottleneck.)
  std::vector<std::string> bad;
  int bad_count = 0;
  for (int k = 0; k < job->frames; ++k) {
    auto f = job->frameAt(k);
    if (!f) return std::unexpected(f.error());
    const auto& cam = f->settings.camera;
    for (const std::string& ext : st->frame_files) {
      const fs::path p = out_dir / frameFileName(k, ext);
      auto h = render::probeImage(p);
      std::string why;
      if (!h) {
        why = h.error().message;
      } else if (h->width != cam.width || h->height != cam.height) {
        why = fmt::format("{}x{}, not the job's {}x{}", h->width, h->height, cam.width, cam.height);
      }
      if (!why.empty()) {
        if (bad.size() < 5) bad.push_back(fmt::format("{} ({})", p.filename().string(), why));
        ++bad_count;
      }
    }
  }
  if (bad_count > 0) {
    std::string list;
    for (const auto& b : bad) list += (list.empty() ? "" : "; ") + b;
    return fail(ErrorCode::kCorrupt,
                fmt::format("{} frame files are missing or unreadable: {}{} (remove any that are "
                            "there and submit again: only missing frames are rendered)",
                            bad_count, list, bad_count > int(bad.size()) ? "; ..." : ""));
  }
  say(log, fmt::format("all {} frames present, of the job's size", job->frames));
  std::vector<std::string> outputs;
  for (int k = 0; k < job->frames; ++k) {
    if (job->outputs.png) outputs.push_back(frameFileName(k, "png"));
    if (job->outputs.exr) outputs.push_back(frameFileName(k, "exr"));
  }
  double movie_ms = 0.0;
  if (job->outputs.movie) {
    const auto tm = Clock::now();
    if (auto ok = render::encodeMovie(out_dir / "frame_%05d.png", job->fps, out_dir / "movie.mp4");
        !ok) {
      return std::unexpected(ok.error());
    }
    movie_ms = msSince(tm);
    outputs.push_back("movie.mp4");
    say(log, fmt::format("movie.mp4 encoded in {:.1f} s", movie_ms / 1e3));
  }
  if (auto ok = writeRunCheckpoint(*job, out_dir, job->frames, job->outputs.movie); !ok) {
    return std::unexpected(ok.error());
  }
  // The tasks' own figures, summed.
  double render_ms = 0.0;
  int attempts_max = 0;
  for (int i = 0; i < st->tasks; ++i) {
    auto text = readFile(taskPath(out_dir, i), 1u << 16);
    if (!text) continue;
    auto j = json::parse(*text, nullptr, false);
    if (j.is_discarded()) continue;
    render_ms += j.value("ms_per_frame", 0.0) * j.value("rendered", 0);
    attempts_max = std::max(attempts_max, j.value("attempt", 0));
  }
  json result = {{"status", "done"},
                 {"job", json::parse(describeJob(*job))},
                 {"figures",
                  {{"frames_done", job->frames},
                   {"render_ms", render_ms},
                   {"movie_ms", movie_ms},
                   {"finish_ms", msSince(t0)},
                   {"wall_s", nowUnix() - st->submitted_unix}}},
                 {"cluster",
                  {{"tasks", st->tasks},
                   {"frames_per_task", st->frames_per_task},
                   {"slurm", st->toJson()["slurm"]},
                   {"most_attempts", attempts_max}}},
                 {"outputs", outputs}};
  if (auto ok = writeFileAtomic(out_dir / "result.json", result.dump(2) + "\n"); !ok) {
    return std::unexpected(ok.error());
  }
  return result;
}

bool Status::ended() const { return phase == "done" || phase == "failed" || phase == "cancelled"; }

Expected<Status> status(const fs::path& out_dir, const Runner& run) {
  auto st = loadState(out_dir);
  if (!st) return std::unexpected(st.error());
  Status s;
  s.state = *st;
  const auto states = slurmStates(*st, run, &s.accounting);
  auto stateOf = [&](const std::string& id) {
    auto it = states.find(id);
    return it == states.end() ? std::string("?") : it->second;
  };
  s.prepare = stateOf(st->prepare_id);
  s.finish = stateOf(st->finish_id);
  std::error_code ec;
  const bool result = fs::exists(out_dir / "result.json", ec);
  int running = 0;
  double ms_sum = 0.0;
  int ms_n = 0;
  for (int i = 0; i < st->tasks; ++i) {
    TaskStatus t;
    t.task = i;
    std::tie(t.begin, t.end) = st->taskRange(i);
    t.slurm = stateOf(fmt::format("{}_{}", st->render_id, i));
    if (auto text = readFile(taskPath(out_dir, i), 1u << 16)) {
      auto j = json::parse(*text, nullptr, false);
      if (!j.is_discarded()) {
        t.attempt = j.value("attempt", 0);
        t.ms_per_frame = j.value("ms_per_frame", 0.0);
      }
    }
    for (int k = t.begin; k < t.end; ++k) {
      t.frames_done += std::all_of(st->frame_files.begin(), st->frame_files.end(),
                                   [&](const std::string& ext) {
                                     return fs::exists(out_dir / frameFileName(k, ext), ec);
                                   })
                           ? 1
                           : 0;
    }
    s.frames_done += t.frames_done;
    if (t.slurm == "RUNNING") ++running;
    if (t.ms_per_frame > 0) {
      ms_sum += t.ms_per_frame;
      ++ms_n;
    }
    s.tasks.push_back(t);
  }
  std::vector<std::string> all = {s.prepare, s.finish};
  for (const auto& t : s.tasks) all.push_back(t.slurm);
  auto any = [&](auto pred) { return std::any_of(all.begin(), all.end(), pred); };
  if (result && (s.finish == "COMPLETED" || s.finish == "?")) {
    s.phase = "done";
  } else if (any(isFailure)) {
    s.phase = "failed";
  } else if (any([](const std::string& x) { return x == "CANCELLED"; })) {
    s.phase = "cancelled";
  } else if (s.finish == "RUNNING" || s.finish == "COMPLETING") {
    s.phase = "finishing";
  } else if (std::any_of(s.tasks.begin(), s.tasks.end(), [](const TaskStatus& t) {
               return t.slurm == "RUNNING" || t.slurm == "COMPLETED" || t.slurm == "COMPLETING";
             })) {
    s.phase = "rendering";
  } else if (s.prepare == "RUNNING" || s.prepare == "COMPLETING" || s.prepare == "COMPLETED") {
    s.phase = "preparing";
  } else if (std::all_of(all.begin(), all.end(), [](const std::string& x) { return x == "?"; })) {
    s.phase = "failed";  // Slurm knows none of the jobs and there is no result
  } else {
    s.phase = "pending";
  }
  if (s.phase == "done") {
    s.eta_s = 0.0;
  } else if (ms_n > 0 && !s.ended()) {
    const int left = st->frames - s.frames_done;
    s.eta_s = left * (ms_sum / ms_n) / 1e3 / std::max(1, running);
  }
  return s;
}

json Status::toJson() const {
  json tasks_j = json::array();
  for (const auto& t : tasks) {
    tasks_j.push_back({{"task", t.task},
                       {"begin", t.begin},
                       {"end", t.end},
                       {"frames_done", t.frames_done},
                       {"slurm", t.slurm},
                       {"attempt", t.attempt},
                       {"ms_per_frame", t.ms_per_frame}});
  }
  return {{"job", state.job_name},
          {"phase", phase},
          {"frames_done", frames_done},
          {"frames_total", state.frames},
          {"eta_s", eta_s},
          {"prepare", prepare},
          {"finish", finish},
          {"accounting", accounting},
          {"slurm", state.toJson()["slurm"]},
          {"tasks", tasks_j}};
}

std::string Status::describe() const {
  std::string s = fmt::format(
      "{}: {} ({}/{} frames{}), Slurm jobs prepare {} [{}], render {} [{} tasks], finish {} "
      "[{}]\n",
      state.job_name, phase, frames_done, state.frames,
      eta_s > 0 ? fmt::format(", about {:.0f} s left", eta_s) : "", state.prepare_id, prepare,
      state.render_id, state.tasks, state.finish_id, finish);
  s += "  task  frames        done  slurm        attempt  ms/frame\n";
  for (const auto& t : tasks) {
    s += fmt::format("  {:>4}  {:>5}-{:<5}  {:>5}  {:<12} {:>7}  {:>8.1f}\n", t.task, t.begin,
                     t.end - 1, t.frames_done, t.slurm, t.attempt, t.ms_per_frame);
  }
  return s;
}

Expected<void> cancel(const fs::path& out_dir, const Runner& run) {
  auto st = loadState(out_dir);
  if (!st) return std::unexpected(st.error());
  auto r = run({"scancel", st->finish_id, st->render_id, st->prepare_id});
  if (!r) return std::unexpected(r.error());
  if (r->status != 0) {
    return fail(ErrorCode::kIo, fmt::format("scancel failed (status {}): {}", r->status, r->err));
  }
  return {};
}

Expected<RunResult> runOnCluster(const ClusterRunOptions& o, const Runner& run) {
  const auto t0 = Clock::now();
  const fs::path out = fs::absolute(o.submit.out_dir).lexically_normal();
  // Re-attach to a live submission of this very job; otherwise submit.
  bool attached = false;
  if (auto prev = loadState(out)) {
    auto s = status(out, run);
    if (s && !s->ended()) {
      Roots roots;
      roots.inputs = o.submit.roots;
      auto resolved = roots.resolved();
      auto job = resolved ? loadJob(o.submit.job_file, *resolved, JobLimits{})
                          : Expected<Job>(std::unexpected(resolved.error()));
      if (job && jobHash(*job) == prev->job_hash) {
        attached = true;
        say(o.log, fmt::format("re-attached to Slurm jobs {}, {}, {} ({})", prev->prepare_id,
                               prev->render_id, prev->finish_id, s->phase));
      } else {
        (void)cancel(out, run);
      }
    }
  }
  if (!attached) {
    auto st = submit(o.submit, run, o.log);
    if (!st) return std::unexpected(st.error());
  }
  RunResult res;
  std::string last_phase;
  for (;;) {
    auto s = status(out, run);
    if (!s) return std::unexpected(s.error());
    if (s->phase != last_phase) {
      say(o.log,
          fmt::format("Slurm: {} ({}/{} frames)", s->phase, s->frames_done, s->state.frames));
      last_phase = s->phase;
    }
    if (o.progress) {
      const std::string stage = s->phase == "finishing" ? "movie" : "frames";
      o.progress(Progress{stage, s->frames_done, s->state.frames,
                          0.95 * s->frames_done / std::max(1, s->state.frames)});
    }
    res.frames_done = s->frames_done;
    if (s->phase == "done") break;
    if (s->ended()) {
      return fail(
          ErrorCode::kIo,
          fmt::format("the Slurm jobs {} ({} of {} frames on disk; logs in {})", s->phase,
                      s->frames_done, s->state.frames, (clusterDir(out) / "logs").string()));
    }
    if (o.should_stop && o.should_stop()) {
      if (auto ok = cancel(out, run); !ok) return std::unexpected(ok.error());
      say(o.log,
          fmt::format("stopped: Slurm jobs cancelled, {} frames on disk stay", s->frames_done));
      res.total_ms = msSince(t0);
      return res;
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(o.poll_s));
  }
  auto text = readFile(out / "result.json", 16u << 20);
  if (!text) return std::unexpected(text.error());
  auto j = json::parse(*text, nullptr, false);
  if (j.is_discarded()) return fail(ErrorCode::kCorrupt, "result.json is not JSON");
  res.completed = true;
  res.outputs = j.value("outputs", std::vector<std::string>{});
  const json fig = j.value("figures", json::object());
  res.render_ms = fig.value("render_ms", 0.0);
  res.movie_ms = fig.value("movie_ms", 0.0);
  res.total_ms = msSince(t0);
  if (o.progress) o.progress(Progress{"done", res.frames_done, res.frames_done, 1.0});
  return res;
}

}  // namespace relcam::daemon::cluster
