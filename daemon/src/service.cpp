#include "relcam/daemon/service.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <signal.h>
#include <spawn.h>
#include <sys/epoll.h>
#include <sys/inotify.h>
#include <sys/signalfd.h>
#include <sys/timerfd.h>
#include <sys/wait.h>
#include <systemd/sd-daemon.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <map>
#include <mutex>
#include <set>

#include "relcam/common/yaml.h"
#include "relcam/daemon/cache.h"
#include "relcam/daemon/journal.h"
#include "relcam/daemon/runner.h"
#include "relcam/daemon/spool.h"

namespace relcam::daemon {

namespace fs = std::filesystem;

namespace {

std::string utcNow() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

class Service {
 public:
  explicit Service(const ServiceOptions& o) : opts_(o), cfg_(o.config) {}
  ~Service() {
    for (int fd : {epfd_, sfd_, ifd_, tfd_}) {
      if (fd >= 0) ::close(fd);
    }
    for (const Slot& sl : slots_) {
      for (int fd : {sl.to, sl.from}) {
        if (fd >= 0) ::close(fd);
      }
    }
  }

  int run();

 private:
  /// To the journal with JOB_ID= and STAGE= (the running job's stage) when stderr is the
  /// journal's stream, else to stderr with a <prio> prefix (journal.h); a job's lines also to
  /// its log file.
  void log(int prio, const std::string& id, const std::string& msg) {
    std::lock_guard lock(log_mutex_);
    std::string stage;
    for (const Slot& sl : slots_) {
      if (sl.busy && !id.empty() && id == sl.id) stage = sl.progress.stage;
    }
    logger_.write(LogEntry{prio, id, stage, msg});
    if (!id.empty()) {
      std::ofstream f(spool_->logFile(id), std::ios::app);
      f << utcNow() << ' ' << msg << '\n';
    }
  }
  Expected<void> setup();
  void reload();
  void notifyStatus();
  void writeJobState(const std::string& id, const std::string& status, const Progress& p,
                     const std::string& error = "");
  /// Starts the next jobs that the free slots may take. Returns whether any job runs.
  bool startNext();
  /// Starts the best job that slot `s` may take beside the other slot's; false if none.
  bool startIn(int s);
  bool anyBusy() const { return slots_[0].busy || slots_[1].busy; }
  void handleCancels();
  nlohmann::json resultBase(const std::string& id, const std::string& status) const;

  ServiceOptions opts_;
  DaemonConfig cfg_;
  std::optional<Spool> spool_;
  int epfd_ = -1, sfd_ = -1, ifd_ = -1, tfd_ = -1;
  int wd_new_ = -1, wd_cancel_ = -1;
  bool stopping_ = false;
  std::mutex log_mutex_;
  Logger logger_ = Logger::forStderr();

  // Two slots, each with its own worker process: slot 0 takes any job; slot 1 only a job
  // that runs beside slot 0's with exactly one of the two using the rig, so the rig is
  // exclusive (one capture at a time) and a render runs beside a capture.
  struct Slot {
    pid_t pid = -1;
    int to = -1, from = -1;
    std::string buf;
    bool busy = false, cancel = false, stop_sent = false;
    bool rig = false;  ///< the running job captures: it holds the rig
    std::string id, name;
    Progress progress;
    std::string started_utc;
  };
  std::array<Slot, 2> slots_;
  Expected<void> spawnWorker(int s);
  void onWorkerReadable(int s);
  void onWorkerLine(int s, const nlohmann::json& ev);
  void onWorkerGone(int s);
  void send(int s, const nlohmann::json& cmd);
  std::map<std::string, int> crashes_;  ///< worker deaths per job
  /// Jobs that could not be moved out of cur/ (a full disk, permissions): not retried in a loop.
  std::set<std::string> stuck_;
  struct Queued {
    int priority = 0;
    bool rig = false;  ///< has a capture stage
  };
  /// What the scheduler reads of a job file (its priority, whether it captures), once each;
  /// the worker parses and validates the whole job.
  Queued peek(const std::string& id, JobPlace place);
  /// The caches back within cfg_.cache_max_bytes (at start and after every job).
  void pruneCaches();
  std::map<std::string, Queued> queued_;
};

Expected<void> Service::setup() {
  if (auto ok = cfg_.prepare(); !ok) return ok;
  auto sp = Spool::open(cfg_.state_dir, true);
  if (!sp) return std::unexpected(sp.error());
  spool_.emplace(std::move(*sp));
  spool_->cleanTmp(24 * 3600.0);
  pruneCaches();

  sigset_t mask;
  sigemptyset(&mask);
  sigaddset(&mask, SIGTERM);
  sigaddset(&mask, SIGINT);
  sigaddset(&mask, SIGHUP);
  // Blocked before any thread starts, so the worker inherits the mask and only the signalfd
  // sees them.
  pthread_sigmask(SIG_BLOCK, &mask, nullptr);
  sfd_ = signalfd(-1, &mask, SFD_CLOEXEC | SFD_NONBLOCK);
  ifd_ = inotify_init1(IN_CLOEXEC | IN_NONBLOCK);
  epfd_ = epoll_create1(EPOLL_CLOEXEC);
  if (sfd_ < 0 || ifd_ < 0 || epfd_ < 0) {
    return fail(ErrorCode::kIo, fmt::format("event setup: {}", std::strerror(errno)), errno);
  }
  wd_new_ = inotify_add_watch(ifd_, spool_->dir("spool/new").c_str(), IN_MOVED_TO | IN_CLOSE_WRITE);
  wd_cancel_ =
      inotify_add_watch(ifd_, spool_->dir("spool/cancel").c_str(), IN_MOVED_TO | IN_CLOSE_WRITE);
  if (wd_new_ < 0 || wd_cancel_ < 0) {
    return fail(ErrorCode::kIo, fmt::format("inotify: {}", std::strerror(errno)), errno);
  }
  for (int fd : {sfd_, ifd_}) {
    epoll_event ev{};
    ev.events = EPOLLIN;
    ev.data.fd = fd;
    epoll_ctl(epfd_, EPOLL_CTL_ADD, fd, &ev);
  }
  std::uint64_t usec = 0;
  if (sd_watchdog_enabled(0, &usec) > 0 && usec > 0) {
    tfd_ = timerfd_create(CLOCK_MONOTONIC, TFD_CLOEXEC | TFD_NONBLOCK);
    itimerspec its{};
    const std::uint64_t half = usec / 2;
    its.it_interval.tv_sec = time_t(half / 1000000);
    its.it_interval.tv_nsec = long((half % 1000000) * 1000);
    its.it_value = its.it_interval;
    timerfd_settime(tfd_, 0, &its, nullptr);
    epoll_event ev{};
    ev.events = EPOLLIN;
    ev.data.fd = tfd_;
    epoll_ctl(epfd_, EPOLL_CTL_ADD, tfd_, &ev);
  }
  return {};
}

void Service::pruneCaches() {
  if (cfg_.cache_max_bytes == 0) return;
  const CachePruneResult r = pruneCache(cfg_.cache_dir, cfg_.cache_max_bytes);
  for (const std::string& e : r.errors) log(4, "", fmt::format("cache: cannot remove {}", e));
  if (const std::string line = describePrune(r, cfg_.cache_max_bytes); !line.empty()) {
    log(6, "", line);
  }
}

void Service::reload() {
  if (!opts_.config_path) {
    log(6, "", "SIGHUP: no configuration file to re-read");
    return;
  }
  sd_notify(0, "RELOADING=1");
  auto c = loadDaemonConfig(*opts_.config_path);
  if (c && c->state_dir != cfg_.state_dir) {
    log(4, "", "SIGHUP: state_dir cannot change while running; restart relcamd");
  } else if (c) {
    if (auto ok = c->prepare(); ok) {
      cfg_ = std::move(*c);
      log(6, "", fmt::format("reloaded {}", cfg_.source));
    } else {
      log(3, "", fmt::format("SIGHUP: {} (keeping the old configuration)", ok.error().describe()));
    }
  } else {
    log(3, "", fmt::format("SIGHUP: {} (keeping the old configuration)", c.error().describe()));
  }
  sd_notify(0, "READY=1");
}

void Service::notifyStatus() {
  std::string status;
  for (const Slot& sl : slots_) {
    if (!sl.busy) continue;
    status += fmt::format("{}job {}: {} {}/{} ({:.0f}%)", status.empty() ? "STATUS=" : "; ",
                          sl.name, sl.progress.stage, sl.progress.frames_done,
                          sl.progress.frames_total, 100.0 * sl.progress.fraction);
  }
  if (status.empty()) {
    status = fmt::format("STATUS=idle, {} queued", spool_->ids(JobPlace::kNew).size());
  }
  sd_notify(0, status.c_str());
}

void Service::writeJobState(const std::string& id, const std::string& status, const Progress& p,
                            const std::string& error) {
  nlohmann::json j = {{"id", id},
                      {"status", status},
                      {"stage", p.stage},
                      {"frames_done", p.frames_done},
                      {"frames_total", p.frames_total},
                      {"fraction", p.fraction},
                      {"updated_utc", utcNow()},
                      {"output_dir", (cfg_.roots.output / id).string()}};
  if (!error.empty()) j["error"] = error;
  if (auto ok = writeState(spool_->stateFile(id), j); !ok) {
    log(4, id, fmt::format("cannot write state: {}", ok.error().describe()));
  }
}

nlohmann::json Service::resultBase(const std::string& id, const std::string& status) const {
  return {{"id", id},
          {"status", status},
          {"output_dir", (cfg_.roots.output / id).string()},
          {"finished_utc", utcNow()}};
}

Expected<void> Service::spawnWorker(int s) {
  Slot& sl = slots_[std::size_t(s)];
  int in_pipe[2], out_pipe[2];
  if (::pipe2(in_pipe, O_CLOEXEC) != 0) {
    return fail(ErrorCode::kIo, fmt::format("pipe: {}", std::strerror(errno)), errno);
  }
  if (::pipe2(out_pipe, O_CLOEXEC) != 0) {
    const int err = errno;
    ::close(in_pipe[0]);
    ::close(in_pipe[1]);
    return fail(ErrorCode::kIo, fmt::format("pipe: {}", std::strerror(err)), err);
  }
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, in_pipe[0], 0);
  posix_spawn_file_actions_adddup2(&fa, out_pipe[1], 1);
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t none;
  sigemptyset(&none);
  posix_spawnattr_setsigmask(&attr, &none);
  // Its own process group: a terminal's Ctrl-C reaches relcamd, which stops the worker cleanly.
  posix_spawnattr_setpgroup(&attr, 0);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETPGROUP);
  const std::string path = opts_.worker.string();
  // Our pid, so that the worker can tell whether we died before it armed PDEATHSIG (worker.h).
  std::string parent = std::to_string(::getpid());
  char flag[] = "--parent";
  char* argv[] = {const_cast<char*>(path.c_str()), flag, parent.data(), nullptr};
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, path.c_str(), &fa, &attr, argv, environ);
  posix_spawn_file_actions_destroy(&fa);
  posix_spawnattr_destroy(&attr);
  ::close(in_pipe[0]);
  ::close(out_pipe[1]);
  if (rc != 0) {
    ::close(in_pipe[1]);
    ::close(out_pipe[0]);
    return fail(ErrorCode::kIo,
                fmt::format("cannot start the worker {}: {}", path, std::strerror(rc)), rc);
  }
  sl.pid = pid;
  sl.to = in_pipe[1];
  sl.from = out_pipe[0];
  sl.buf.clear();
  ::fcntl(sl.from, F_SETFL, O_NONBLOCK);
  epoll_event ev{};
  ev.events = EPOLLIN;
  ev.data.fd = sl.from;
  epoll_ctl(epfd_, EPOLL_CTL_ADD, sl.from, &ev);
  log(6, "", fmt::format("worker {} started (pid {})", path, pid));
  return {};
}

void Service::send(int s, const nlohmann::json& cmd) {
  const int to = slots_[std::size_t(s)].to;
  if (to < 0) return;
  const std::string line = cmd.dump() + "\n";
  std::size_t off = 0;
  while (off < line.size()) {
    const ssize_t n = ::write(to, line.data() + off, line.size() - off);
    if (n < 0) {
      if (errno == EINTR) continue;
      return;  // the worker died: its EOF is handled by the loop
    }
    off += std::size_t(n);
  }
}

Service::Queued Service::peek(const std::string& id, JobPlace place) {
  auto known = queued_.find(id);
  if (known != queued_.end()) return known->second;
  Queued q;
  if (auto root =
          yaml::parseFile(spool_->jobFile({id, place}), yaml::Limits{256u << 10, 8, 50000, 4096})) {
    if (const yaml::Node* p = root->find("priority")) {
      if (auto v = yaml::asInteger(*p, -100, 100)) q.priority = int(*v);
    }
    q.rig = root->find("capture") != nullptr;
  }
  return queued_.emplace(id, q).first->second;
}

bool Service::startNext() {
  if (stopping_) return anyBusy();
  // Slot 0 first: slot 1 is only ever beside a running slot 0.
  if (!slots_[0].busy) startIn(0);
  if (slots_[0].busy && !slots_[1].busy) startIn(1);
  return anyBusy();
}

bool Service::startIn(int s) {
  Slot& sl = slots_[std::size_t(s)];
  const Slot& other = slots_[std::size_t(1 - s)];
  // Beside a running job, only one that differs in its use of the rig.
  auto fits = [&](const Queued& q) { return !other.busy || q.rig != other.rig; };
  // Interrupted jobs first (they were claimed before a crash), then the queue by priority.
  std::string id;
  bool resumed = false;
  Queued chosen;
  for (const std::string& c : spool_->ids(JobPlace::kCur)) {
    if (stuck_.contains(c) || (other.busy && c == other.id)) continue;
    const Queued q = peek(c, JobPlace::kCur);
    if (!fits(q)) continue;
    id = c;
    chosen = q;
    resumed = true;
    break;
  }
  if (id.empty()) {
    int best = -1000;
    for (const std::string& cand : spool_->ids(JobPlace::kNew)) {
      const Queued q = peek(cand, JobPlace::kNew);
      if (fits(q) && q.priority > best) {
        best = q.priority;
        id = cand;
        chosen = q;
      }
    }
    if (id.empty()) return false;
  }
  if (sl.pid < 0) {
    if (auto ok = spawnWorker(s); !ok) {
      log(3, "", ok.error().describe());
      return false;
    }
  }
  if (resumed) {
    log(6, id, "resuming an interrupted job");
  } else if (auto ok = spool_->claim(id); !ok) {
    queued_.erase(id);
    log(4, id, ok.error().describe());
    return false;  // somebody moved it; the inotify event brings us back
  }
  queued_.erase(id);
  sl.busy = true;
  sl.rig = chosen.rig;
  sl.id = id;
  const auto dash = id.find('-', id.find('-') + 1);
  sl.name = dash == std::string::npos ? id : id.substr(dash + 1);
  sl.cancel = false;
  sl.stop_sent = false;
  sl.started_utc = utcNow();
  sl.progress = Progress{"load", 0, 0, 0.0};
  if (other.busy) {
    log(6, id,
        fmt::format("starting beside {} ({} the rig)", other.name,
                    chosen.rig ? "using" : "not using"));
  }
  writeJobState(id, "running", sl.progress);
  std::vector<std::string> inputs;
  for (const auto& r : cfg_.roots.inputs) inputs.push_back(r.string());
  nlohmann::json run = {{"cmd", "run"},
                        {"id", id},
                        {"job_file", spool_->jobFile({id, JobPlace::kCur}).string()},
                        {"out_dir", (cfg_.roots.output / id).string()},
                        {"cache", (cfg_.cache_dir / "tables").string()},
                        {"panorama_cache", (cfg_.cache_dir / "panoramas").string()},
                        {"threads", cfg_.threads},
                        {"inputs", inputs},
                        {"limits", limitsToJson(cfg_.limits)}};
  if (cfg_.cluster.enabled) {
    const ClusterConfig& k = cfg_.cluster;
    run["cluster"] = {{"partition", k.partition},
                      {"frames_per_task", k.frames_per_task},
                      {"cpus_per_task", k.cpus_per_task},
                      {"attempts", k.attempts},
                      {"poll_s", k.poll_s},
                      {"relcam", k.relcam}};
  }
  send(s, run);
  notifyStatus();
  return true;
}

void Service::onWorkerReadable(int s) {
  Slot& sl = slots_[std::size_t(s)];
  char chunk[8192];
  while (true) {
    const ssize_t n = ::read(sl.from, chunk, sizeof chunk);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) break;
    if (n <= 0) {
      onWorkerGone(s);
      return;
    }
    sl.buf.append(chunk, std::size_t(n));
    if (sl.buf.size() > (16u << 20)) {
      log(3, "", "the worker floods its pipe: restarting it");
      ::kill(sl.pid, SIGKILL);
      onWorkerGone(s);
      return;
    }
  }
  std::size_t nl;
  while ((nl = sl.buf.find('\n')) != std::string::npos) {
    auto j = nlohmann::json::parse(sl.buf.substr(0, nl), nullptr, false);
    sl.buf.erase(0, nl + 1);
    if (!j.is_discarded() && j.is_object()) onWorkerLine(s, j);
  }
}

void Service::onWorkerLine(int s, const nlohmann::json& ev) {
  Slot& sl = slots_[std::size_t(s)];
  const std::string type = ev.value("event", "");
  const std::string id = ev.value("id", "");
  if (type == "ready") return;
  if (!sl.busy || id != sl.id) return;
  if (type == "log") {
    log(6, id, ev.value("msg", ""));
    return;
  }
  if (type == "progress") {
    sl.progress = Progress{ev.value("stage", ""), ev.value("frames_done", 0),
                           ev.value("frames_total", 0), ev.value("fraction", 0.0)};
    writeJobState(id, "running", sl.progress);
    notifyStatus();
    return;
  }
  if (type != "end") return;
  crashes_.erase(id);
  const Progress progress = sl.progress;
  const bool cancelled = sl.cancel;
  const std::string started = sl.started_utc;
  // The slot stays busy until the job has left cur/, so that no other slot resumes it.
  const std::string status = ev.value("status", "failed");
  auto res = resultBase(id, status);
  res["started_utc"] = started;
  if (ev.contains("job")) res["job"] = ev["job"];
  if (ev.contains("result")) res["figures"] = ev["result"];
  if (status == "failed") {
    const auto& e = ev.contains("error") ? ev["error"] : nlohmann::json::object();
    const std::string msg = e.value("message", "unknown error");
    log(3, id, fmt::format("failed: {}", msg));
    res["error"] = e;
    if (auto ok = spool_->finish(id, JobPlace::kCur, false, res); !ok) {
      log(3, id, ok.error().describe());
      stuck_.insert(id);
    }
    writeJobState(id, "failed", progress, msg);
  } else if (status == "stopped" && cancelled) {
    log(6, id, fmt::format("cancelled after {} frames", progress.frames_done));
    res["status"] = "cancelled";
    (void)spool_->finish(id, JobPlace::kCur, false, res);
    spool_->clearCancel(id);
    writeJobState(id, "cancelled", progress);
  } else if (status == "stopped") {
    // SIGTERM: the job stays in cur/ and resumes at the next start.
    log(6, id,
        fmt::format("interrupted after {} frames; resumes at the next start",
                    progress.frames_done));
    writeJobState(id, "interrupted", progress);
  } else {
    const auto& f = res.contains("figures") ? res["figures"] : nlohmann::json::object();
    log(6, id,
        fmt::format("done: {} frames in {:.0f} ms ({} tables built, {} from the cache)",
                    f.value("frames_done", 0), f.value("total_ms", 0.0), f.value("tables_built", 0),
                    f.value("tables_loaded", 0)));
    if (f.contains("outputs")) res["outputs"] = f["outputs"];
    if (auto ok = spool_->finish(id, JobPlace::kCur, true, res); !ok) {
      log(3, id, ok.error().describe());
      stuck_.insert(id);
    }
    writeJobState(id, "done", progress);
  }
  sl.busy = false;
  sl.id.clear();
  pruneCaches();
}

void Service::onWorkerGone(int s) {
  Slot& sl = slots_[std::size_t(s)];
  epoll_ctl(epfd_, EPOLL_CTL_DEL, sl.from, nullptr);
  ::close(sl.from);
  ::close(sl.to);
  sl.from = sl.to = -1;
  int wstatus = 0;
  ::waitpid(sl.pid, &wstatus, 0);
  const std::string how = WIFSIGNALED(wstatus)
                              ? fmt::format("killed by signal {}", WTERMSIG(wstatus))
                              : fmt::format("exit status {}", WEXITSTATUS(wstatus));
  sl.pid = -1;
  if (!sl.busy) {
    if (!stopping_) log(4, "", fmt::format("the worker ended ({})", how));
    return;
  }
  sl.busy = false;
  const std::string id = sl.id;
  const Progress progress = sl.progress;
  sl.id.clear();
  const int n = ++crashes_[id];
  if (n >= 3) {
    log(3, id, fmt::format("the worker died {} times on this job ({}): failing it", n, how));
    auto res = resultBase(id, "failed");
    res["error"] = {{"code", "worker"},
                    {"message", fmt::format("the worker died {} times ({})", n, how)}};
    (void)spool_->finish(id, JobPlace::kCur, false, res);
    writeJobState(id, "failed", progress, res["error"]["message"]);
    crashes_.erase(id);
  } else {
    log(4, id, fmt::format("the worker died ({}); restarting it to resume the job", how));
    writeJobState(id, "interrupted", progress);
  }
}

void Service::handleCancels() {
  for (const std::string& id : spool_->cancelRequests()) {
    bool running = false;
    for (int s = 0; s < 2; ++s) {
      Slot& sl = slots_[std::size_t(s)];
      if (!sl.busy || id != sl.id) continue;
      running = true;
      if (!sl.cancel) {
        log(6, id, "cancel requested: stopping after the current frame");
        sl.cancel = true;
        send(s, {{"cmd", "stop"}});
      }
    }
    if (running) continue;
    if (spool_->claim(id)) {
      log(6, id, "cancelled before it started");
      (void)spool_->finish(id, JobPlace::kCur, false, resultBase(id, "cancelled"));
      writeJobState(id, "cancelled", {});
    }
    spool_->clearCancel(id);
  }
}

int Service::run() {
  if (auto ok = setup(); !ok) {
    log(3, "", ok.error().describe());
    sd_notifyf(0, "STATUS=failed: %s\nERRNO=%d", ok.error().message.c_str(),
               ok.error().sys_errno ? ok.error().sys_errno : 22);
    return 1;
  }
  sd_notify(0, "READY=1");
  log(6, "",
      fmt::format("ready: spool {}, outputs {}, {} input root(s)", cfg_.state_dir.string(),
                  cfg_.roots.output.string(), cfg_.roots.inputs.size()));
  handleCancels();
  startNext();
  if (!slots_[0].busy && slots_[0].pid < 0 && !opts_.exit_when_idle) {
    // Start a worker now, so that the first job does not wait for its libraries to load.
    if (auto ok = spawnWorker(0); !ok) log(3, "", ok.error().describe());
  }
  notifyStatus();
  while (true) {
    if (!anyBusy() && (stopping_ || opts_.exit_when_idle)) {
      if (stopping_ || !startNext()) break;
    }
    epoll_event evs[8];
    const int n = epoll_wait(epfd_, evs, 8, -1);
    if (n < 0) {
      if (errno == EINTR) continue;
      log(3, "", fmt::format("epoll: {}", std::strerror(errno)));
      break;
    }
    bool rescan = false;
    for (int i = 0; i < n; ++i) {
      const int fd = evs[i].data.fd;
      if (fd == sfd_) {
        signalfd_siginfo si{};
        while (::read(sfd_, &si, sizeof si) == ssize_t(sizeof si)) {
          if (si.ssi_signo == SIGHUP) {
            reload();
          } else if (!stopping_) {
            stopping_ = true;
            sd_notify(0, "STOPPING=1");
            log(6, "", anyBusy() ? "stopping after the current frame" : "stopping");
            for (int s = 0; s < 2; ++s) {
              Slot& sl = slots_[std::size_t(s)];
              if (sl.busy && !sl.stop_sent) {
                sl.stop_sent = true;
                send(s, {{"cmd", "stop"}});
              }
            }
          }
        }
      } else if (fd == ifd_) {
        alignas(inotify_event) char buf[4096];
        ssize_t len;
        while ((len = ::read(ifd_, buf, sizeof buf)) > 0) {
          for (char* p = buf; p < buf + len;) {
            auto* ev = reinterpret_cast<inotify_event*>(p);
            if (ev->mask & IN_Q_OVERFLOW) log(4, "", "inotify queue overflow: rescanning");
            p += sizeof(inotify_event) + ev->len;
          }
        }
        rescan = true;
      } else if (fd == tfd_) {
        std::uint64_t ticks;
        (void)!::read(tfd_, &ticks, sizeof ticks);
        sd_notify(0, "WATCHDOG=1");
      } else {
        for (int s = 0; s < 2; ++s) {
          const Slot& sl = slots_[std::size_t(s)];
          if (fd != sl.from || sl.from < 0) continue;
          const bool was_busy = sl.busy;
          onWorkerReadable(s);
          rescan = rescan || (was_busy && !slots_[std::size_t(s)].busy);
          break;
        }
      }
    }
    if (rescan) {
      handleCancels();
      if (!stopping_) startNext();
      notifyStatus();
    }
  }
  for (Slot& sl : slots_) {
    if (sl.pid <= 0) continue;
    // Closing its stdin ends an idle worker.
    ::close(sl.to);
    sl.to = -1;
    int wstatus = 0;
    ::waitpid(sl.pid, &wstatus, 0);
    sl.pid = -1;
  }
  log(6, "", "stopped");
  return 0;
}

}  // namespace

int runService(const ServiceOptions& options) {
  Service s(options);
  return s.run();
}

}  // namespace relcam::daemon
