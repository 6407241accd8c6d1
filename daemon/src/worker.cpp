#include "relcam/daemon/worker.h"

#include <fmt/format.h>
#include <signal.h>
#include <sys/prctl.h>
#include <unistd.h>

#include <atomic>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "relcam/daemon/cluster.h"
#include "relcam/daemon/job.h"
#include "relcam/daemon/runner.h"

namespace relcam::daemon {

namespace {

namespace fs = std::filesystem;

class Worker {
 public:
  Worker(int in_fd, int out_fd) : in_(in_fd), out_(out_fd) {}

  int run() {
    emit({{"event", "ready"}, {"pid", ::getpid()}});
    std::thread reader([this] { readLoop(); });
    while (true) {
      nlohmann::json cmd;
      {
        std::unique_lock lock(mutex_);
        cv_.wait(lock, [this] { return eof_ || !queue_.empty(); });
        // After EOF nothing is started: relcamd is gone or closing.
        if (eof_ || queue_.empty()) break;
        cmd = std::move(queue_.front());
        queue_.pop_front();
      }
      runOne(cmd);
    }
    reader.join();
    return 0;
  }

 private:
  void emit(const nlohmann::json& j) {
    const std::string line = j.dump() + "\n";
    std::lock_guard lock(out_mutex_);
    std::size_t off = 0;
    while (off < line.size()) {
      const ssize_t n = ::write(out_, line.data() + off, line.size() - off);
      if (n < 0) {
        if (errno == EINTR) continue;
        return;  // relcamd is gone: PDEATHSIG ends us
      }
      off += std::size_t(n);
    }
  }

  void readLoop() {
    std::string buf;
    char chunk[4096];
    while (true) {
      const ssize_t n = ::read(in_, chunk, sizeof chunk);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) break;
      buf.append(chunk, std::size_t(n));
      std::size_t nl;
      while ((nl = buf.find('\n')) != std::string::npos) {
        auto j = nlohmann::json::parse(buf.substr(0, nl), nullptr, false);
        buf.erase(0, nl + 1);
        if (j.is_discarded() || !j.is_object()) continue;
        const std::string c = j.value("cmd", "");
        if (c == "stop") {
          stop_ = true;
        } else if (c == "run") {
          // A stop applies to the run before it in the stream, never to a later one.
          std::lock_guard lock(mutex_);
          stop_ = false;
          queue_.push_back(std::move(j));
          cv_.notify_one();
        }
      }
    }
    stop_ = true;
    std::lock_guard lock(mutex_);
    eof_ = true;
    cv_.notify_one();
  }

  void runOne(const nlohmann::json& cmd) {
    const std::string id = cmd.value("id", "");
    auto failWith = [&](const Error& e) {
      emit({{"event", "end"},
            {"id", id},
            {"status", "failed"},
            {"error",
             {{"code", errorCodeName(e.code)}, {"message", e.message}, {"errno", e.sys_errno}}}});
    };
    Roots roots;
    for (const auto& r : cmd.value("inputs", std::vector<std::string>{}))
      roots.inputs.emplace_back(r);
    auto resolved = roots.resolved();
    if (!resolved) return failWith(resolved.error());
    const JobLimits limits = limitsFromJson(cmd.value("limits", nlohmann::json::object()));
    auto job = loadJob(cmd.value("job_file", ""), *resolved, limits);
    if (!job) return failWith(job.error());
    RunOptions ro;
    ro.out_dir = cmd.value("out_dir", "");
    ro.table_cache = cmd.value("cache", "");
    ro.panorama_cache = cmd.value("panorama_cache", "");
    ro.threads = cmd.value("threads", 0);
    ro.should_stop = [this] { return stop_.load(); };
    ro.renderers = &renderers_;
    ro.progress = [&](const Progress& p) {
      emit({{"event", "progress"},
            {"id", id},
            {"stage", p.stage},
            {"frames_done", p.frames_done},
            {"frames_total", p.frames_total},
            {"fraction", p.fraction}});
    };
    ro.log = [&](std::string_view m) { emit({{"event", "log"}, {"id", id}, {"msg", m}}); };
    emit({{"event", "log"},
          {"id", id},
          {"msg", fmt::format("started: {} frames of {}", job->frames,
                              job->frame.view.metric.describe())}});
    auto r = cmd.contains("cluster") ? runClustered(cmd, *job, *resolved, ro) : runJob(*job, ro);
    if (!r) return failWith(r.error());
    nlohmann::json end = {{"event", "end"},
                          {"id", id},
                          {"status", r->completed ? "done" : "stopped"},
                          {"result", r->toJson()},
                          {"job", nlohmann::json::parse(describeJob(*job))}};
    emit(end);
  }

  /// The render stage on Slurm (relcamd.yaml `cluster:`, docs/cluster.md).
  static Expected<RunResult> runClustered(const nlohmann::json& cmd, const Job& job,
                                          const Roots& roots, const RunOptions& ro) {
    const nlohmann::json& k = cmd["cluster"];
    cluster::ClusterRunOptions co;
    co.submit.job_file = cmd.value("job_file", "");
    co.submit.roots = roots.inputs;
    co.submit.out_dir = ro.out_dir;
    co.submit.partition = k.value("partition", "");
    co.submit.frames_per_task = k.value("frames_per_task", 20);
    co.submit.cpus_per_task = k.value("cpus_per_task", 1);
    co.submit.attempts = k.value("attempts", 3);
    co.submit.relcam = k.value("relcam", "");
    if (co.submit.relcam.empty()) {
      // relcam beside relcam-worker (a build tree), else the installed bin/relcam.
      std::error_code ec;
      const fs::path self = fs::read_symlink("/proc/self/exe", ec).parent_path();
      co.submit.relcam = fs::exists(self / "relcam", ec)
                             ? self / "relcam"
                             : self.parent_path().parent_path() / "bin/relcam";
    }
    co.poll_s = k.value("poll_s", 2.0);
    co.should_stop = ro.should_stop;
    co.progress = ro.progress;
    co.log = ro.log;
    if (ro.log)
      ro.log(fmt::format("rendering on Slurm: {} frames in tasks of {}", job.frames,
                         co.submit.frames_per_task));
    return cluster::runOnCluster(co, cluster::systemRunner());
  }

  int in_, out_;
  std::mutex mutex_, out_mutex_;
  std::condition_variable cv_;
  std::deque<nlohmann::json> queue_;
  bool eof_ = false;
  std::atomic<bool> stop_{false};
  RendererCache renderers_;
};

}  // namespace

int workerMain(int in_fd, int out_fd, pid_t parent) {
  // Die with relcamd; if it is already gone, stop now. The pid comes from relcamd: read at
  // entry, getppid() would already be the reaper's when relcamd died before we got here.
  if (parent <= 0) parent = ::getppid();
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (::getppid() != parent) return 1;
  ::signal(SIGPIPE, SIG_IGN);
  // SIGTERM from systemd's KillMode=mixed goes to relcamd only; relcamd stops us over the pipe.
  Worker w(in_fd, out_fd);
  return w.run();
}

}  // namespace relcam::daemon
