#include "relcam/daemon/worker.h"

#include <fmt/format.h>
#include <signal.h>
#include <sys/prctl.h>
#include <unistd.h>

#include <atomic>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "relcam/daemon/job.h"
#include "relcam/daemon/runner.h"

namespace relcam::daemon {

namespace {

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
        if (queue_.empty()) break;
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
          std::lock_guard lock(mutex_);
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
    stop_ = false;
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
    auto r = runJob(*job, ro);
    if (!r) return failWith(r.error());
    nlohmann::json end = {{"event", "end"},
                          {"id", id},
                          {"status", r->completed ? "done" : "stopped"},
                          {"result", r->toJson()},
                          {"job", nlohmann::json::parse(describeJob(*job))}};
    emit(end);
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

int workerMain(int in_fd, int out_fd) {
  // Die with relcamd; if it is already gone, stop now.
  const pid_t parent = ::getppid();
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (::getppid() != parent) return 1;
  ::signal(SIGPIPE, SIG_IGN);
  // SIGTERM from systemd's KillMode=mixed goes to relcamd only; relcamd stops us over the pipe.
  Worker w(in_fd, out_fd);
  return w.run();
}

}  // namespace relcam::daemon
