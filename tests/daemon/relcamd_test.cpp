// relcamd as a process: the sd_notify protocol without systemd, end to end through the spool,
// cancel and priorities, hostile job files, and crash safety under SIGKILL at seeded points.
#include <fcntl.h>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <spawn.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include "bad_jobs.h"
#include "relcam/common/process.h"
#include "relcam/daemon/cli.h"
#include "relcam/daemon/spool.h"
#include "relcamd_fixture.h"
#include "test_util.h"

namespace {

using relcam::test::Clock;
using relcam::test::Relcamd;
using relcam::test::RelcamdTest;
using relcam::test::secondsSince;

using relcam::test::slurp;

/// A NOTIFY_SOCKET listener that records each datagram with its sender's pid. It reads all the
/// time, as systemd does: a sender blocks once max_dgram_qlen datagrams are unread.
class NotifySocket {
 public:
  struct Message {
    std::string text;
    pid_t pid = 0;
    double t = 0;
  };
  explicit NotifySocket(const fs::path& path) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
    fs::remove(path);
    EXPECT_EQ(::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    int on = 1;
    ::setsockopt(fd_, SOL_SOCKET, SO_PASSCRED, &on, sizeof on);
    reader_ = std::thread([this] { readLoop(); });
  }
  ~NotifySocket() {
    done_ = true;
    reader_.join();
    ::close(fd_);
  }
  /// Waits for the next datagram (after the last one returned) containing `needle`.
  std::optional<Message> waitFor(const std::string& needle, double timeout_s) {
    const auto t0 = Clock::now();
    do {
      {
        std::lock_guard lock(mutex_);
        for (; cursor_ < all_.size(); ++cursor_) {
          if (all_[cursor_].text.find(needle) != std::string::npos) return all_[cursor_++];
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    } while (secondsSince(t0) < timeout_s);
    return std::nullopt;
  }
  void resetClock() { start_ = Clock::now(); }
  std::vector<Message> all() {
    std::lock_guard lock(mutex_);
    return all_;
  }

 private:
  void readLoop() {
    while (!done_) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 20) <= 0) continue;
      char buf[4096];
      alignas(cmsghdr) char ctl[CMSG_SPACE(sizeof(ucred))];
      iovec iov{buf, sizeof buf};
      msghdr mh{};
      mh.msg_iov = &iov;
      mh.msg_iovlen = 1;
      mh.msg_control = ctl;
      mh.msg_controllen = sizeof ctl;
      const ssize_t n = ::recvmsg(fd_, &mh, 0);
      if (n <= 0) continue;
      Message m{std::string(buf, std::size_t(n)), 0, secondsSince(start_)};
      for (cmsghdr* c = CMSG_FIRSTHDR(&mh); c; c = CMSG_NXTHDR(&mh, c)) {
        if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_CREDENTIALS) {
          ucred cr{};
          std::memcpy(&cr, CMSG_DATA(c), sizeof cr);
          m.pid = cr.pid;
        }
      }
      std::lock_guard lock(mutex_);
      all_.push_back(std::move(m));
    }
  }
  int fd_ = -1;
  std::atomic<bool> done_{false};
  std::thread reader_;
  std::mutex mutex_;
  Clock::time_point start_ = Clock::now();
  std::vector<Message> all_;
  std::size_t cursor_ = 0;
};

std::string smallJob(const std::string& name, int frames, int priority = 0, bool movie = false) {
  return fmt::format(R"(version: 1
name: {}
priority: {}
panorama: panoramas/forest.exr
render:
  metric: {{kind: schwarzschild, r_obs: 12}}
  axis: {{yaw: 180}}
  camera: {{width: 64, height: 36, fov_deg: 100}}
sequence:
  frames: {}
  keyframes:
    r_obs: [[0, 12], [1, 4]]
outputs: {{png: true, exr: true, movie: {}}}
)",
                     name, priority, frames, movie ? "true" : "false");
}

/// smallJob's 300-frame radius ramp from r0 to r1: 300 tables of its own.
std::string rampJob(const std::string& name, double r0, double r1) {
  std::string text = smallJob(name, 300);
  const std::string keys = "[[0, 12], [1, 4]]";
  text.replace(text.find(keys), keys.size(), fmt::format("[[0, {}], [1, {}]]", r0, r1));
  return text;
}

/// The aberration tables in a cache directory: their count and bytes (a table being pruned just
/// now is not counted).
std::pair<std::size_t, std::uintmax_t> cachedTables(const fs::path& dir) {
  std::uintmax_t bytes = 0;
  std::size_t n = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().extension() != ".lut") continue;
    std::error_code ec;
    const std::uintmax_t size = e.file_size(ec);
    if (ec) continue;
    bytes += size;
    ++n;
  }
  return {n, bytes};
}

TEST_F(RelcamdTest, NotifyProtocolReadyStatusWatchdogStopping) {
  Relcamd d(dir_);
  NotifySocket sock(dir_ / "notify.sock");
  sock.resetClock();
  d.start({}, {"NOTIFY_SOCKET=" + (dir_ / "notify.sock").string(), "WATCHDOG_USEC=200000"});
  auto ready = sock.waitFor("READY=1", 10.0);
  ASSERT_TRUE(ready) << slurp(d.log());
  EXPECT_EQ(ready->pid, d.pid()) << "READY=1 must come from the main pid (NotifyAccess=main)";
  std::cerr << fmt::format("[relcamd] spawn to READY=1: {:.1f} ms\n", ready->t * 1e3);
  EXPECT_LT(ready->t, 2.0);
  auto status = sock.waitFor("STATUS=", 5.0);
  ASSERT_TRUE(status);
  EXPECT_NE(status->text.find("idle"), std::string::npos) << status->text;
  // WATCHDOG=1 every WatchdogSec/2 = 100 ms from the main loop.
  auto w1 = sock.waitFor("WATCHDOG=1", 2.0);
  auto w2 = sock.waitFor("WATCHDOG=1", 2.0);
  auto w3 = sock.waitFor("WATCHDOG=1", 2.0);
  ASSERT_TRUE(w1 && w2 && w3);
  EXPECT_EQ(w3->pid, d.pid());
  EXPECT_NEAR(w3->t - w2->t, 0.1, 0.08);
  // A job's progress shows in STATUS=.
  const std::string id = d.submit(writeJob("s", smallJob("s", 4)));
  auto running = sock.waitFor("STATUS=job s:", 20.0);
  ASSERT_TRUE(running) << slurp(d.log());
  ASSERT_TRUE(d.waitFor(id, "done", 60.0)) << slurp(d.log());
  ::kill(d.pid(), SIGTERM);
  auto stopping = sock.waitFor("STOPPING=1", 5.0);
  ASSERT_TRUE(stopping);
  EXPECT_EQ(stopping->pid, d.pid());
  EXPECT_EQ(d.wait(10.0), std::optional<int>(0)) << slurp(d.log());
  // Every message came from the main pid, and the log uses sd-daemon priority prefixes.
  for (const auto& m : sock.all()) EXPECT_EQ(m.pid, ready->pid) << m.text;
  const std::string log = slurp(d.log());
  EXPECT_NE(log.find("<6>relcamd: ready"), std::string::npos) << log;
}

// `relcam submit` validates with the daemon's own roots and limits before it spools: a bad job
// is refused with exit 2 and its file:line:column, and nothing reaches the spool; a good one
// lands in new/ as one whole file.
TEST_F(RelcamdTest, SubmitValidatesFirstAndABadJobNeverReachesTheSpool) {
  Relcamd d(dir_);
  auto entries = [&](const char* sub) {
    std::size_t n = 0;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(d.state() / "spool" / sub, ec)) {
      (void)e;
      ++n;
    }
    return n;
  };
  const std::string good = smallJob("good", 2);
  auto sub = [&](const std::string& from, const std::string& to) {
    std::string t = good;
    t.replace(t.find(from), from.size(), to);
    return t;
  };
  struct Case {
    std::string name, text, expect;
  };
  const std::vector<Case> cases = {
      {"unknown-key", sub("priority: 0", "priority: 0\nbogus: 1"),
       ":4:1: unknown key 'bogus' (known: "},
      {"traversal", sub("panoramas/forest.exr", "../../etc/passwd"), ":4:11: panorama"},
      {"huge", sub("frames: 2", "frames: 1000000000"), ":10:11: sequence.frames"},
      {"nan", sub("r_obs: 12}", "r_obs: .nan}"), "render.metric.r_obs"},
  };
  for (const Case& c : cases) {
    const fs::path file = writeJob(c.name, c.text);
    std::string out, err;
    EXPECT_EQ(d.cli({"submit", file.string()}, &out, &err), 2) << c.name;
    EXPECT_NE(err.find(file.string() + ":"), std::string::npos) << c.name << ": " << err;
    EXPECT_NE(err.find(c.expect), std::string::npos)
        << c.name << ": '" << c.expect << "' not in " << err;
    EXPECT_TRUE(out.empty()) << c.name << ": printed an id " << out;
    EXPECT_EQ(entries("new"), 0u) << c.name;
    EXPECT_EQ(entries("tmp"), 0u) << c.name;
  }
  const std::string id = d.submit(writeJob("good", good));
  EXPECT_FALSE(id.empty());
  EXPECT_EQ(entries("new"), 1u);
  EXPECT_EQ(entries("tmp"), 0u);
  EXPECT_EQ(slurp(d.state() / "spool/new" / (id + ".yaml")), good);
}

TEST_F(RelcamdTest, EndToEndSubmitRunDoneWithResultAndLogs) {
  Relcamd d(dir_);
  d.start();
  const std::string id = d.submit(writeJob("e2e", smallJob("e2e", 5, 0, true)));
  ASSERT_TRUE(d.waitFor(id, "done", 120.0)) << slurp(d.log());
  auto st = d.status(id);
  EXPECT_EQ(st["frames_done"], 5);
  const fs::path out = d.state() / "output" / id;
  for (int k = 0; k < 5; ++k) {
    EXPECT_TRUE(fs::exists(out / fmt::format("frame_{:05d}.png", k)));
    EXPECT_TRUE(fs::exists(out / fmt::format("frame_{:05d}.exr", k)));
  }
  EXPECT_GT(fs::file_size(out / "movie.mp4"), 1000u);
  auto result = nlohmann::json::parse(slurp(d.state() / "spool/done" / (id + ".result.json")));
  EXPECT_EQ(result["status"], "done");
  EXPECT_EQ(result["outputs"].size(), 11u);
  EXPECT_EQ(result["figures"]["frames_done"], 5);
  EXPECT_EQ(result["job"]["frames"], 5);
  std::string logs;
  EXPECT_EQ(d.cli({"logs", id}, &logs), 0);
  EXPECT_NE(logs.find("started: 5 frames"), std::string::npos) << logs;
  std::string list;
  EXPECT_EQ(d.cli({"list"}, &list), 0);
  EXPECT_NE(list.find(id), std::string::npos);
  EXPECT_NE(list.find("done"), std::string::npos);
  ::kill(d.pid(), SIGTERM);
  EXPECT_EQ(d.wait(10.0), std::optional<int>(0));
}

// The kernel drops inotify events past fs.inotify.max_queued_events and queues IN_Q_OVERFLOW
// instead: a job whose rename into new/ was dropped is found by the rescan that follows.
TEST_F(RelcamdTest, AnInotifyQueueOverflowRescansAndFindsTheDroppedJob) {
  int max_events = 16384;
  std::ifstream("/proc/sys/fs/inotify/max_queued_events") >> max_events;
  ASSERT_GT(max_events, 0);
  ASSERT_LE(max_events, 1 << 20) << "too many events to overflow the queue in a test";
  Relcamd d(dir_);
  d.start();
  const std::string first = d.submit(writeJob("before", smallJob("before", 2)));
  ASSERT_TRUE(d.waitFor(first, "done", 60.0)) << slurp(d.log());
  // Stopped, relcamd reads nothing: more closed-after-write files in new/ than the queue holds
  // (each under its own name: identical events would be coalesced), then the job.
  ASSERT_EQ(::kill(d.pid(), SIGSTOP), 0);
  const fs::path spool_new = d.state() / "spool/new";
  for (int k = 0; k < max_events + 64; ++k) {
    std::ofstream(spool_new / fmt::format(".noise-{}", k)) << 'x';
  }
  const std::string id = d.submit(writeJob("after", smallJob("after", 2)));
  ASSERT_EQ(::kill(d.pid(), SIGCONT), 0);
  EXPECT_TRUE(d.waitFor(id, "done", 60.0)) << slurp(d.log());
  EXPECT_NE(slurp(d.log()).find("inotify queue overflow: rescanning"), std::string::npos)
      << slurp(d.log());
  // The dot files are not jobs: none was claimed, failed or moved.
  std::size_t left = 0;
  for (const auto& e : fs::directory_iterator(spool_new)) {
    if (e.path().filename().string().starts_with(".noise-")) ++left;
  }
  EXPECT_EQ(left, std::size_t(max_events + 64));
  EXPECT_TRUE(fs::is_empty(d.state() / "spool/failed"));
  ::kill(d.pid(), SIGTERM);
  EXPECT_EQ(d.wait(10.0), std::optional<int>(0));
}

// `relcam status JOB --wait` on a terminal (a pty): one line redrawn in place with `\r`, its bar
// and frame count rising as the job renders, then the final line and exit 0. Through a pipe (the
// in-process CLI's string stream) the same command prints the final line alone.
TEST_F(RelcamdTest, StatusWaitOnATerminalRedrawsAProgressBar) {
  Relcamd d(dir_);
  d.start();
  // 400 small frames: about 2 s here, some 20 redraws at relcam's 100 ms.
  const std::string id = d.submit(writeJob("bar", smallJob("bar", 400)));
  int master = -1;
  const pid_t pid = ::forkpty(&master, nullptr, nullptr, nullptr);
  ASSERT_GE(pid, 0) << std::strerror(errno);
  if (pid == 0) {
    const std::string bin = std::string(RELCAM_BINARY_DIR) + "/relcam";
    const std::string cfg = d.config().string();
    ::execl(bin.c_str(), bin.c_str(), "status", id.c_str(), "--wait", "--config", cfg.c_str(),
            static_cast<char*>(nullptr));
    ::_exit(127);
  }
  std::string out;
  const auto t0 = Clock::now();
  bool timed_out = true;
  while (secondsSince(t0) < 120.0) {
    pollfd p{master, POLLIN, 0};
    if (::poll(&p, 1, 200) <= 0) continue;
    char buf[4096];
    const ssize_t n = ::read(master, buf, sizeof buf);
    if (n <= 0) {  // EIO once relcam has exited and closed the terminal
      timed_out = false;
      break;
    }
    out.append(buf, std::size_t(n));
  }
  if (timed_out) ::kill(pid, SIGKILL);
  int st = 0;
  ASSERT_EQ(::waitpid(pid, &st, 0), pid);
  ::close(master);
  ASSERT_FALSE(timed_out) << out;
  EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << out;

  // Each redraw starts with '\r' (the terminal turns the final '\n' into "\r\n").
  std::vector<std::string> lines;
  for (std::size_t at = 0; at <= out.size();) {
    const std::size_t end = std::min(out.find('\r', at), out.size());
    std::string seg = out.substr(at, end - at);
    while (!seg.empty() && seg.back() == '\n') seg.pop_back();
    if (!seg.empty()) lines.push_back(seg);
    at = end + 1;
  }
  ASSERT_FALSE(lines.empty()) << out;
  int last_done = -1, last_hashes = -1, in_between = 0;
  for (const std::string& l : lines) {
    EXPECT_EQ(l.find(id), 0u) << l;
    const auto slash = l.find("/400 ");
    if (slash == std::string::npos) continue;  // queued: no frame count yet
    const int done = std::atoi(l.substr(l.rfind(' ', slash) + 1).c_str());
    const auto open = l.find(" [");
    ASSERT_NE(open, std::string::npos) << l;
    const int hashes = int(std::count(l.begin() + long(open), l.begin() + long(open) + 23, '#'));
    EXPECT_GE(done, last_done) << l;
    EXPECT_GE(hashes, last_hashes) << l;
    if (done > 0 && done < 400) ++in_between;
    last_done = done;
    last_hashes = hashes;
  }
  EXPECT_GE(in_between, 3) << "the bar was not redrawn while the job ran:\n" << out;
  EXPECT_NE(lines.back().find("done"), std::string::npos) << lines.back();
  EXPECT_NE(lines.back().find("[####################] 100% 400/400"), std::string::npos)
      << lines.back();

  std::string piped;
  ASSERT_EQ(d.cli({"status", id, "--wait"}, &piped), 0);
  EXPECT_EQ(piped.find('\r'), std::string::npos) << piped;
  EXPECT_EQ(std::count(piped.begin(), piped.end(), '\n'), 1) << piped;
  ::kill(d.pid(), SIGTERM);
  EXPECT_EQ(d.wait(10.0), std::optional<int>(0));
}

// cache_max_mb: after each job relcamd keeps its caches within the budget, least recently used
// first. Two jobs of 300 tables each (about 2.4 kB a table) overflow 1 MB; the first job's go,
// the second's stay, and a re-run of the second builds none.
TEST_F(RelcamdTest, CachesArePrunedToTheirBudgetLeastRecentlyUsedFirst) {
  Relcamd d(dir_);
  std::ofstream(d.config(), std::ios::app) << "cache_max_mb: 1\n";
  d.start();
  auto job = [&](const std::string& name, double r0, double r1) {
    return d.submit(writeJob(name, rampJob(name, r0, r1)));
  };
  auto tables = [&] { return cachedTables(d.state() / "cache/tables"); };
  const std::string first = job("first", 30, 20);
  ASSERT_TRUE(d.waitFor(first, "done", 120.0)) << slurp(d.log());
  const auto [n1, bytes1] = tables();
  EXPECT_GE(n1, 290u);
  EXPECT_LT(bytes1, std::uintmax_t(1) << 20) << "the first job alone must fit the budget";
  const std::string second = job("second", 12, 4);
  ASSERT_TRUE(d.waitFor(second, "done", 120.0)) << slurp(d.log());
  // The job's state says done before relcamd prunes: wait for the prune's line.
  const auto t0 = Clock::now();
  while (slurp(d.log()).find("cache: removed ") == std::string::npos && secondsSince(t0) < 30.0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const auto [n2, bytes2] = tables();
  EXPECT_LE(bytes2, std::uintmax_t(1) << 20);
  EXPECT_LT(n2, n1 + 290u);
  const std::string log = slurp(d.log());
  EXPECT_NE(log.find("cache: removed "), std::string::npos) << log;
  EXPECT_NE(log.find(" MB of 1 MB in use"), std::string::npos) << log;
  const std::string again = job("again", 12, 4);
  ASSERT_TRUE(d.waitFor(again, "done", 120.0)) << slurp(d.log());
  const std::string log2 = slurp(d.log());
  const auto at = log2.find(again + ": done:");
  ASSERT_NE(at, std::string::npos) << log2;
  const std::string line = log2.substr(at, log2.find('\n', at) - at);
  EXPECT_NE(line.find("(0 tables built, 300 from the cache)"), std::string::npos) << line;
  ::kill(d.pid(), SIGTERM);
  EXPECT_EQ(d.wait(10.0), std::optional<int>(0));
}

TEST_F(RelcamdTest, RelcamRunKeepsItsCacheWithinCacheMaxMb) {
  // relcam run --cache DIR: tables in DIR, panoramas in DIR/panoramas, pruned after the job.
  const fs::path cache = dir_ / "run-cache";
  auto run = [&](const std::string& name, double r0, double r1, const std::string& max_mb) {
    std::string text = rampJob(name, r0, r1);
    const std::string pano = "panorama: panoramas/forest.exr";
    text.replace(text.find(pano), pano.size(), "panorama: grid:512");
    auto r = relcam::runProgramCapture(
        {std::string(RELCAM_BINARY_DIR) + "/relcam", "run", writeJob(name, text).string(), "--out",
         (dir_ / "out" / name).string(), "--cache", cache.string(), "--cache-max-mb", max_mb});
    EXPECT_TRUE(r);
    if (r) {
      EXPECT_EQ(r->status, 0) << r->err;
    }
    return r ? r->err : std::string();
  };
  auto tables = [&] { return cachedTables(cache); };
  const std::string first = run("first", 30, 20, "1");
  const auto [n1, bytes1] = tables();
  EXPECT_GE(n1, 290u);
  EXPECT_LT(bytes1, std::uintmax_t(1) << 20) << "the first job alone must fit the budget";
  EXPECT_EQ(first.find("cache: removed "), std::string::npos) << first;
  const std::string second = run("second", 12, 4, "1");
  const auto [n2, bytes2] = tables();
  EXPECT_LE(bytes2, std::uintmax_t(1) << 20);
  EXPECT_LT(n2, n1 + 290u);
  EXPECT_NE(second.find("relcam run: cache: removed "), std::string::npos) << second;
  EXPECT_NE(second.find(" MB of 1 MB in use"), std::string::npos) << second;
  // The second job's tables were used last: they stayed, and a re-run builds none.
  const std::string again = run("again", 12, 4, "1");
  EXPECT_NE(again.find("0 built, 300 cached"), std::string::npos) << again;
  // 0: no limit, nothing removed.
  const std::string unbounded = run("unbounded", 40, 30, "0");
  EXPECT_EQ(unbounded.find("cache: removed "), std::string::npos) << unbounded;
  EXPECT_GE(tables().first, n2 + 290u);
  // A negative budget is refused by the option's check.
  auto bad = relcam::runProgramCapture({std::string(RELCAM_BINARY_DIR) + "/relcam", "run",
                                        (dir_ / "first.yaml").string(), "--cache-max-mb=-1"});
  ASSERT_TRUE(bad);
  EXPECT_NE(bad->status, 0);
  EXPECT_NE(bad->err.find("--cache-max-mb"), std::string::npos) << bad->err;
}

// Device faults and SIGTERM in a capture, through relcamd: SIGTERM mid-capture parks the head,
// keeps the shots and exits 0 well within the unit's TimeoutStopSec (30 s); the camera is
// unplugged for 60 s (of the rig's time) at each start's third shot, which the job waits out
// (capture.device_wait_s) before and after the restart, and the job completes with every shot.
TEST_F(RelcamdTest, SigtermInACaptureParksAndDeviceFaultsAreWaitedOutAcrossARestart) {
  Relcamd d(dir_);
  std::string text = relcam::test::writeCaptureJob(dir_ / "in", "cap", 2, 256);
  text.replace(text.find("rig: rig.yaml"), 13, "rig: rig.yaml\n  device_wait_s: 600");
  text.replace(text.find("plan: full"), 10, "plan: region:-180:180:-25:25");  // a band: 18 shots
  {
    std::string rig = slurp(dir_ / "in/rig.yaml");
    const auto at = rig.find('\n', rig.find("    frame_interval_ms:"));
    rig.insert(at + 1, "    faults: [{at_capture: 2, fault: unplug, for_s: 60}]\n");
    std::ofstream(dir_ / "in/rig.yaml") << rig;
  }
  std::ofstream(dir_ / "in/cap.yaml") << text;
  const std::string id = d.submit(dir_ / "in/cap.yaml");
  const fs::path out = d.state() / "output" / id;
  auto shotsOnDisk = [&] {
    auto j = nlohmann::json::parse(slurp(out / "capture/capture.json"), nullptr, false);
    return j.is_discarded() ? 0 : int(j.value("shots", nlohmann::json::array()).size());
  };
  d.start();
  const auto t0 = Clock::now();
  while (shotsOnDisk() < 5 && secondsSince(t0) < 120) {
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  ASSERT_GE(shotsOnDisk(), 5) << slurp(d.log());
  const auto t_term = Clock::now();
  ::kill(d.pid(), SIGTERM);
  ASSERT_EQ(d.wait(30.0), std::optional<int>(0)) << slurp(d.log());
  const double stop_s = secondsSince(t_term);
  const int kept = shotsOnDisk();
  std::cerr << fmt::format(
      "[relcamd] SIGTERM in the capture: exit 0 after {:.2f} s, {} shots kept\n", stop_s, kept);
  const auto planned = nlohmann::json::parse(slurp(out / "capture/capture.json"))["plan"]["shots"];
  ASSERT_GT(planned.size(), 10u);
  EXPECT_LT(kept, int(planned.size()));
  std::string log = slurp(d.log());
  EXPECT_NE(log.find("(the set is kept; the rig is parked)"), std::string::npos) << log;
  EXPECT_EQ(d.status(id).value("status", ""), "interrupted");

  d.start({"--exit-when-idle"});
  ASSERT_EQ(d.wait(300.0), std::optional<int>(0)) << slurp(d.log());
  ASSERT_EQ(d.status(id).value("status", ""), "done") << slurp(d.log());
  log = slurp(d.log());
  std::size_t waits = 0, backs = 0;
  for (std::size_t at = log.find("waiting up to 600 s for the device"); at != std::string::npos;
       at = log.find("waiting up to 600 s for the device", at + 1)) {
    ++waits;
  }
  for (std::size_t at = log.find("the device is back"); at != std::string::npos;
       at = log.find("the device is back", at + 1)) {
    ++backs;
  }
  // One in each start that reached its third shot: the first if it kept 3 or more, the second
  // if 3 or more were left for it.
  const std::size_t want = (kept >= 3 ? 1u : 0u) + (int(planned.size()) - kept >= 3 ? 1u : 0u);
  EXPECT_GE(want, 1u);
  EXPECT_EQ(waits, want) << log;
  EXPECT_EQ(backs, want) << log;
  const auto result =
      nlohmann::json::parse(slurp(d.state() / "spool/done" / (id + ".result.json")));
  EXPECT_EQ(result["figures"]["capture"]["shots"].get<std::size_t>(), planned.size())
      << result.dump();
  EXPECT_EQ(result["figures"]["capture"]["skipped"].get<int>(), kept) << result.dump();
  EXPECT_TRUE(fs::exists(out / "panorama.exr"));
}

TEST_F(RelcamdTest, CancelPriorityAndSigtermResume) {
  Relcamd d(dir_);
  // Queued before the daemon runs: the high-priority job goes first.
  const std::string low = d.submit(writeJob("low", smallJob("low", 3, -5)));
  const std::string high = d.submit(writeJob("high", smallJob("high", 3, 50)));
  const std::string doomed = d.submit(writeJob("doomed", smallJob("doomed", 3)));
  ASSERT_EQ(d.cli({"cancel", "doomed"}), 0);
  d.start();
  ASSERT_TRUE(d.waitFor(low, "done", 120.0)) << slurp(d.log());
  EXPECT_EQ(d.status(high).value("status", ""), "done");
  EXPECT_EQ(d.status(doomed).value("status", ""), "cancelled");
  const std::string log = slurp(d.log());
  EXPECT_LT(log.find(high + ": started"), log.find(low + ": started")) << log;
  EXPECT_EQ(log.find(doomed + ": started"), std::string::npos);

  // A long job cancelled while it runs stops after its current frame.
  const std::string longer = d.submit(writeJob("long", smallJob("long", 400)));
  const auto t0 = Clock::now();
  while (d.status(longer).value("frames_done", 0) < 2 && secondsSince(t0) < 60) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(d.cli({"cancel", longer}), 0);
  ASSERT_TRUE(d.waitFor(longer, "cancelled", 30.0)) << slurp(d.log());
  EXPECT_LT(d.status(longer).value("frames_done", 400), 400);

  // SIGTERM mid-job: exit 0, the job stays claimed, and the next start finishes it.
  const std::string resumed = d.submit(writeJob("resumed", smallJob("resumed", 60)));
  const auto t1 = Clock::now();
  while (d.status(resumed).value("frames_done", 0) < 2 && secondsSince(t1) < 60) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ::kill(d.pid(), SIGTERM);
  EXPECT_EQ(d.wait(20.0), std::optional<int>(0)) << slurp(d.log());
  const int at_stop = d.status(resumed).value("frames_done", 0);
  EXPECT_EQ(d.status(resumed).value("status", ""), "interrupted");
  EXPECT_LT(at_stop, 60);
  d.start({"--exit-when-idle"});
  EXPECT_EQ(d.wait(120.0), std::optional<int>(0)) << slurp(d.log());
  EXPECT_EQ(d.status(resumed).value("status", ""), "done");
  EXPECT_NE(slurp(d.log()).find(fmt::format("resuming at frame {}", at_stop)), std::string::npos)
      << slurp(d.log());
}

TEST_F(RelcamdTest, HostileJobFilesFailClearlyAndTheDaemonKeepsServing) {
  Relcamd d(dir_);
  // Set up the spool, then drop the corpus straight into new/ (as a writer that skipped
  // `relcam submit` would), with one good job last.
  d.start({"--exit-when-idle"});
  ASSERT_EQ(d.wait(30.0), std::optional<int>(0));
  std::ofstream(dir_ / "in/pano.exr") << "x";
  fs::create_symlink("/etc/passwd", dir_ / "in/escape.exr");
  const auto cases = relcam::test::badJobs((dir_ / "in").string());
  ASSERT_GE(cases.size(), 200u);
  int i = 0;
  for (const auto& c : cases) {
    std::ofstream(d.state() / "spool/new" /
                      fmt::format("20000101T000000{:03d}-000000-{}.yaml", i++ % 1000, c.name),
                  std::ios::binary)
        << c.text;
  }
  std::ofstream(d.state() / "spool/new/20991231T000000000-000000-good.yaml") << smallJob("good", 2);
  const auto t0 = Clock::now();
  d.start({"--exit-when-idle"});
  EXPECT_EQ(d.wait(300.0), std::optional<int>(0)) << slurp(d.log());
  std::cerr << fmt::format("[relcamd] {} hostile jobs rejected in {:.1f} s\n", cases.size(),
                           secondsSince(t0));
  int failed = 0;
  for (const auto& e : fs::directory_iterator(d.state() / "spool/failed")) {
    if (e.path().extension() != ".json") continue;
    auto r = nlohmann::json::parse(slurp(e.path()), nullptr, false);
    ASSERT_FALSE(r.is_discarded()) << e.path();
    EXPECT_EQ(r.value("status", ""), "failed");
    const std::string msg = r["error"].value("message", "");
    EXPECT_FALSE(msg.empty()) << e.path();
    EXPECT_NE(msg.find(".yaml"), std::string::npos) << e.path() << ": " << msg;
    ++failed;
  }
  EXPECT_EQ(failed, int(cases.size()));
  EXPECT_TRUE(fs::exists(d.state() / "spool/done/20991231T000000000-000000-good.result.json"));
  EXPECT_TRUE(fs::is_empty(d.state() / "spool/new"));
  EXPECT_TRUE(fs::is_empty(d.state() / "spool/cur"));
  // The worker never crashed on any of them.
  EXPECT_EQ(slurp(d.log()).find("the worker died"), std::string::npos);
}

TEST_F(RelcamdTest, SigkillAtSeededPointsLosesNothingAndResumesByteIdentical) {
  // 120 frames: each kill lets the job advance 0-2 frames plus what renders during its random
  // delay and before the kill lands (2.3 frames a kill on a quiet machine, 3.5 measured on a
  // faster one, where 60 frames gave only 17 kills), and 20 kills must land before the job ends.
  constexpr int kFrames = 120;
  const std::string text = smallJob("crash", kFrames, 0, true);
  // The uninterrupted run.
  Relcamd ref(dir_ / "ref");
  const std::string ref_id = ref.submit(writeJob("crash", text));
  ref.start({"--exit-when-idle"});
  const auto t_ref = Clock::now();
  ASSERT_EQ(ref.wait(300.0), std::optional<int>(0)) << slurp(ref.log());
  const double ref_s = secondsSince(t_ref);
  const fs::path ref_out = ref.state() / "output" / ref_id;
  std::map<std::string, std::string> reference;
  for (const auto& e : fs::directory_iterator(ref_out)) {
    const std::string name = e.path().filename().string();
    if (name.front() != '.') reference[name] = slurp(e.path());
  }
  ASSERT_EQ(reference.size(), std::size_t(2 * kFrames + 1));  // PNG + EXR frames + movie

  // The same job, killed with SIGKILL at 20 seeded points: each a progress mark (frames on
  // disk, from the job's state file) plus a random delay, so kills land while tables are built,
  // frames rendered and written, the checkpoint renamed, the movie encoded, or the worker starts.
  Relcamd d(dir_ / "crash");
  const std::string id = d.submit(writeJob("crash", text));
  const fs::path out = d.state() / "output" / id;
  std::mt19937 rng(20261213);
  // Each kill waits for 0 to 2 more frames on disk (the checkpoint, the truth after a crash)
  // than the last, then a random 0-15 ms: kills land in the worker's start-up, table builds,
  // renders, writes and renames, and the movie.
  std::discrete_distribution<int> more({2, 4, 3});
  std::uniform_real_distribution<double> extra(0.0, 0.015);
  auto framesOnDisk = [&] {
    auto j = nlohmann::json::parse(slurp(out / ".checkpoint.json"), nullptr, false);
    return j.is_discarded() ? 0 : j.value("frames_done", 0);
  };
  std::map<std::string, int> stages;
  int kills = 0;
  for (int k = 0; k < 20; ++k) {
    const int target = framesOnDisk() + more(rng);
    d.start({"--exit-when-idle"});
    const auto t0 = Clock::now();
    while (framesOnDisk() < target && secondsSince(t0) < 60 && !d.wait(0.0)) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(extra(rng)));
    if (d.wait(0.0)) continue;  // it finished first: nothing left to kill
    const auto orphans = d.kill9();
    ASSERT_TRUE(orphans.empty()) << "pid " << *orphans.begin() << " outlived relcamd, kill " << k;
    ++kills;
    auto st = d.status(id);
    stages[st.value("stage", "queued")]++;
    std::cerr << fmt::format("[relcamd] kill {}: {} frames on disk, stage {}\n", k, framesOnDisk(),
                             st.value("stage", "queued"));
    // No partial file is ever visible under an output name.
    if (fs::exists(out)) {
      for (const auto& e : fs::directory_iterator(out)) {
        const std::string name = e.path().filename().string();
        if (name.front() == '.') continue;
        ASSERT_TRUE(reference.contains(name)) << "unexpected output " << name;
        ASSERT_TRUE(slurp(e.path()) == reference[name]) << name << " differs after kill " << k;
      }
    }
    // The job is in exactly one place.
    int places = 0;
    for (const char* p : {"new", "cur", "done", "failed"}) {
      places += fs::exists(d.state() / "spool" / p / (id + ".yaml"));
    }
    ASSERT_EQ(places, 1) << "after kill " << k;
  }
  std::string seen;
  for (const auto& [s, n] : stages) seen += fmt::format(" {}:{}", s, n);
  std::cerr << fmt::format("[relcamd] {} kills (reference run {:.2f} s); stage at kill:{}\n", kills,
                           ref_s, seen);
  EXPECT_GE(kills, 18);
  EXPECT_GE(stages["frames"], 10);
  // Finish, and compare everything.
  d.start({"--exit-when-idle"});
  ASSERT_EQ(d.wait(300.0), std::optional<int>(0)) << slurp(d.log());
  ASSERT_EQ(d.status(id).value("status", ""), "done") << slurp(d.log());
  int compared = 0;
  for (const auto& [name, bytes] : reference) {
    ASSERT_TRUE(fs::exists(out / name)) << name;
    EXPECT_TRUE(slurp(out / name) == bytes) << name << " differs from the uninterrupted run";
    ++compared;
  }
  EXPECT_EQ(compared, 2 * kFrames + 1);
}

// A job that captures its panorama on the simulated rig, stitches it and renders, killed with
// SIGKILL at 20 seeded points spread over the four stages (capture, stitch, a frame's table,
// the frame's render and write; counted where the disk says each landed): each restart resumes the
// capture at its first missing shot, stitches again if the stitch was cut, and renders from the
// last frame; every output (images, panorama, frames) equals the uninterrupted run's bytes, and no
// partial file ever shows under an output name.
TEST_F(RelcamdTest, SigkillAcrossCaptureStitchTablesAndFramesResumesByteIdentical) {
  constexpr int kFrames = 60;
  auto outputsOf = [](const fs::path& out) {
    std::map<std::string, std::string> files;
    if (!fs::exists(out)) return files;
    for (const auto& e : fs::recursive_directory_iterator(out)) {
      if (!e.is_regular_file()) continue;
      const std::string rel = fs::relative(e.path(), out).string();
      const std::string name = e.path().filename().string();
      // Hidden: checkpoints and temporaries. capture.json records wall-clock shot times and
      // stitch-report.json the stitch's timings: not part of the byte-identity claim.
      if (name.front() == '.' || name == "capture.json" || name == "stitch-report.json") continue;
      files[rel] = slurp(e.path());
    }
    return files;
  };
  Relcamd ref(dir_ / "ref");
  // 60 frames of 320 x 180 (the helper's are 48 x 27): the render stage must outlast a stall of
  // this process on a loaded machine, or the job finishes before its render-stage kills (in CI
  // 30 tiny frames, a table each, were all done within one such stall).
  // Kerr (a = 0.9) at a 0.005 px budget: each frame's table takes about 20 ms to build
  // (Schwarzschild's at 0.05 px, 2 ms), so a kill aimed just after a frame's checkpoint lands
  // in the next frame's table build.
  auto bigFrames = [](std::string text) {
    for (const auto& [from, to] :
         {std::pair<std::string, std::string>{"camera: {width: 48, height: 27,",
                                              "camera: {width: 320, height: 180,"},
          {"metric: {kind: schwarzschild, r_obs: 10}",
           "metric: {kind: kerr, a: 0.9, r_obs: 10}\n  budget_px: 0.005"}}) {
      const auto at = text.find(from);
      EXPECT_NE(at, std::string::npos) << from;
      if (at != std::string::npos) text.replace(at, from.size(), to);
    }
    return text;
  };
  const std::string ref_text =
      bigFrames(relcam::test::writeCaptureJob(dir_ / "ref/in", "lab", kFrames, 256));
  std::ofstream(dir_ / "ref/in/lab.yaml") << ref_text;
  const std::string ref_id = ref.submit(dir_ / "ref/in/lab.yaml");
  ref.start({"--exit-when-idle"});
  const auto t_ref = Clock::now();
  ASSERT_EQ(ref.wait(600.0), std::optional<int>(0)) << slurp(ref.log());
  const double ref_s = secondsSince(t_ref);
  const auto ref_status = ref.status(ref_id);
  ASSERT_EQ(ref_status.value("status", ""), "done") << slurp(ref.log());
  if (getenv("RELCAM_TEST_VERBOSE")) std::cerr << slurp(ref.log()) << "\n";
  const auto reference = outputsOf(ref.state() / "output" / ref_id);
  std::size_t images = 0;
  for (const auto& [name, bytes] : reference) images += name.starts_with("capture/shot-") ? 1 : 0;
  ASSERT_EQ(images, 48u);
  ASSERT_TRUE(reference.contains("panorama.exr"));
  ASSERT_TRUE(reference.contains(fmt::format("frame_{:05d}.exr", kFrames - 1)));

  Relcamd d(dir_ / "crash");
  const std::string text =
      bigFrames(relcam::test::writeCaptureJob(dir_ / "crash/in", "lab", kFrames, 256));
  std::ofstream(dir_ / "crash/in/lab.yaml") << text;
  const std::string id = d.submit(dir_ / "crash/in/lab.yaml");
  const fs::path out = d.state() / "output" / id;
  auto shotsOnDisk = [&] {
    auto j = nlohmann::json::parse(slurp(out / "capture/capture.json"), nullptr, false);
    return j.is_discarded() ? 0 : int(j.value("shots", nlohmann::json::array()).size());
  };
  auto framesOnDisk = [&] {
    auto j = nlohmann::json::parse(slurp(out / ".checkpoint.json"), nullptr, false);
    return j.is_discarded() ? 0 : j.value("frames_done", 0);
  };
  // Every frame has its own table (r_obs changes), written to the cache before its frame.
  auto tablesOnDisk = [&] {
    int n = 0;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(d.state() / "cache/tables", ec)) {
      n += e.path().extension() == ".lut" ? 1 : 0;
    }
    return n;
  };
  // Where the job is, from what it left on disk (the status file may lag a kill): the capture
  // until all 48 shots are recorded, the stitch until the panorama is written, then, until the
  // last frame's checkpoint, "table" (the next frame's table is not in the cache yet: the kill
  // came in the load or the table build) or "frame" (it is: the kill came in the render or the
  // frame's write, or in the load of a restart that finds the table cached), then the movie.
  auto phaseOnDisk = [&]() -> std::string {
    if (shotsOnDisk() < 48) return "capture";
    if (!fs::exists(out / "panorama.exr")) return "stitch";
    if (framesOnDisk() >= kFrames) return "movie";
    return tablesOnDisk() > framesOnDisk() ? "frame" : "table";
  };
  std::mt19937 rng(20261214);
  std::uniform_int_distribution<int> more_shots(2, 7);
  std::uniform_real_distribution<double> jitter(0.0, 0.015), into_stitch(0.05, 3.0),
      into_table(0.0, 0.002);
  std::map<std::string, int> stages;
  // The schedule adapts to the machine's speed: each start aims at the earliest stage that
  // still wants kills (up to 8 in the capture, 4 in the stitch, the rest in tables and
  // frames), and the kill is counted where the disk says it landed.
  int kills = 0;
  bool finished = false;
  for (int k = 0; k < 40 && kills < 20 && !finished; ++k) {
    d.start({"--exit-when-idle"});
    const auto t0 = Clock::now();
    auto keepWaiting = [&] { return secondsSince(t0) < 180 && !d.wait(0.0); };
    const std::string phase = phaseOnDisk();
    if (phase == "capture" && stages["capture"] < 8) {
      const int target = shotsOnDisk() + more_shots(rng);
      while (shotsOnDisk() < target && keepWaiting()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
      std::this_thread::sleep_for(std::chrono::duration<double>(jitter(rng)));
    } else if ((phase == "capture" || phase == "stitch") && stages["stitch"] < 4) {
      while (shotsOnDisk() < 48 && keepWaiting()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      }
      // Into the stitch, but never past its end.
      const double delay = into_stitch(rng);
      const auto ts = Clock::now();
      while (secondsSince(ts) < delay && !fs::exists(out / "panorama.exr") && keepWaiting()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      }
    } else {
      // Once the panorama is there, alternately: killed 0-2 ms after one more frame's
      // checkpoint (in the next frame's table build), or a few ms after the next frame's table
      // is in the cache (in its render or its write).
      while (!fs::exists(out / "panorama.exr") && keepWaiting()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      }
      if (k % 2 == 0) {
        const int target = framesOnDisk() + 1;
        while (framesOnDisk() < target && keepWaiting()) {
          std::this_thread::sleep_for(std::chrono::microseconds(200));
        }
        std::this_thread::sleep_for(std::chrono::duration<double>(into_table(rng)));
      } else {
        while (tablesOnDisk() <= framesOnDisk() && keepWaiting()) {
          std::this_thread::sleep_for(std::chrono::milliseconds(1));
        }
        std::this_thread::sleep_for(std::chrono::duration<double>(jitter(rng)));
      }
    }
    if (auto rc = d.wait(0.0)) {  // it finished first
      ASSERT_EQ(*rc, 0) << slurp(d.log());
      finished = true;
      break;
    }
    const auto orphans = d.kill9();
    ASSERT_TRUE(orphans.empty()) << "pid " << *orphans.begin() << " outlived relcamd, kill " << k;
    ++kills;
    const std::string at = phaseOnDisk();
    stages[at]++;
    std::cerr << fmt::format(
        "[relcamd] kill {}: in {} (status says {}), {} shots, {} frames on disk\n", k, at,
        d.status(id).value("stage", "queued"), shotsOnDisk(), framesOnDisk());
    // Nothing partial under an output name; what is there is the reference's bytes.
    for (const auto& [name, bytes] : outputsOf(out)) {
      ASSERT_TRUE(reference.contains(name)) << "unexpected output " << name << " after kill " << k;
      ASSERT_TRUE(bytes == reference.at(name)) << name << " differs after kill " << k;
    }
    if (fs::exists(out / "capture/capture.json")) {
      ASSERT_FALSE(
          nlohmann::json::parse(slurp(out / "capture/capture.json"), nullptr, false).is_discarded())
          << "capture.json torn after kill " << k;
    }
  }
  std::string seen;
  for (const auto& [s, n] : stages) seen += fmt::format(" {}:{}", s, n);
  std::cerr << fmt::format("[relcamd] {} kills (reference run {:.1f} s); where they landed:{}\n",
                           kills, ref_s, seen);
  EXPECT_EQ(kills, 20) << "the job finished before its 20 kills";
  EXPECT_GE(stages["capture"], 6);
  EXPECT_GE(stages["stitch"], 2);
  // Every other frame-stage start is aimed at the next table's build, but the kill's own
  // latency lets most 20 ms builds finish first: 1-3 of the kills land in one a run here. The
  // render stage as a whole (tables and frames) must get its share; the split is reported.
  EXPECT_GE(stages["table"] + stages["frame"], 6);
  if (!finished) {
    d.start({"--exit-when-idle"});
    ASSERT_EQ(d.wait(600.0), std::optional<int>(0)) << slurp(d.log());
  }
  ASSERT_EQ(d.status(id).value("status", ""), "done") << slurp(d.log());
  const auto got = outputsOf(out);
  EXPECT_EQ(got.size(), reference.size());
  for (const auto& [name, bytes] : reference) {
    ASSERT_TRUE(got.contains(name)) << name;
    EXPECT_TRUE(got.at(name) == bytes) << name << " differs from the uninterrupted run";
  }
}

// relcamd killed between spawning its worker and the worker's first instruction. The worker
// used to take getppid() at entry as relcamd's pid: by then it was the reaper's, the
// PDEATHSIG check passed, and the run relcamd had queued was started after EOF, so an orphan
// rendered the job beside the next relcamd's worker (CI's SIGKILL test saw frames appear
// between kills). Now relcamd passes its pid and a run queued at EOF is never started.
TEST_F(RelcamdTest, AWorkerWhoseRelcamdDiedAtItsSpawnNeverRunsTheJob) {
  // Orphans come to this process, so that it can reap them and read how they ended.
  ASSERT_EQ(::prctl(PR_SET_CHILD_SUBREAPER, 1), 0);
  const fs::path job = writeJob("orphan", smallJob("orphan", 40));
  const fs::path out = dir_ / "out";
  const nlohmann::json run = {{"cmd", "run"},
                              {"id", "orphan"},
                              {"job_file", job.string()},
                              {"out_dir", out.string()},
                              {"cache", (dir_ / "cache").string()},
                              {"threads", 1},
                              {"inputs", {(fs::path(RELCAM_SOURCE_DIR) / "data").string()}},
                              {"limits", nlohmann::json::object()}};
  std::ofstream(dir_ / "commands") << run.dump() << "\n";
  const std::string worker = std::string(RELCAM_BINARY_DIR) + "/relcam-worker";
  auto spawnWorker = [&](pid_t parent, const fs::path& events) {
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 0, (dir_ / "commands").c_str(), O_RDONLY, 0);
    posix_spawn_file_actions_addopen(&fa, 1, events.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    std::string pid = std::to_string(parent);
    char flag[] = "--parent";
    char* argv[] = {const_cast<char*>(worker.c_str()), flag, pid.data(), nullptr};
    pid_t w = -1;
    const int rc = posix_spawn(&w, worker.c_str(), &fa, nullptr, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    return rc == 0 ? w : pid_t(-1);
  };
  for (int trial = 0; trial < 3; ++trial) {
    const fs::path events = dir_ / fmt::format("events-{}", trial);
    int fds[2];
    ASSERT_EQ(::pipe(fds), 0);
    const pid_t relcamd = ::fork();
    ASSERT_GE(relcamd, 0);
    if (relcamd == 0) {
      // The "relcamd": starts its worker with its own pid and dies at once.
      const pid_t w = spawnWorker(::getpid(), events);
      (void)!::write(fds[1], &w, sizeof w);
      ::_exit(0);
    }
    ::close(fds[1]);
    pid_t w = -1;
    ASSERT_EQ(::read(fds[0], &w, sizeof w), ssize_t(sizeof w));
    ::close(fds[0]);
    ASSERT_EQ(::waitpid(relcamd, nullptr, 0), relcamd);
    ASSERT_GT(w, 0) << "cannot start " << worker;
    int st = 0;
    const auto t0 = Clock::now();
    pid_t r = 0;
    while ((r = ::waitpid(w, &st, WNOHANG)) == 0 && secondsSince(t0) < 60) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    if (r == 0) {
      ::kill(w, SIGKILL);
      ::waitpid(w, &st, 0);
      FAIL() << "the orphaned worker was still running after 60 s: " << slurp(events);
    }
    // It stopped at its parent check (exit 1), or its PDEATHSIG fired (the parent was still
    // there at the check): either way before it read a command.
    EXPECT_TRUE((WIFEXITED(st) && WEXITSTATUS(st) == 1) ||
                (WIFSIGNALED(st) && WTERMSIG(st) == SIGKILL))
        << "status " << st;
    EXPECT_EQ(slurp(events).find("\"end\""), std::string::npos) << slurp(events);
    EXPECT_FALSE(fs::exists(out / ".checkpoint.json"));
  }
  // A worker whose relcamd lives but closes its pipe right after a run: it exits, and never
  // renders the job to its end (a queued run is not started after EOF; one already started
  // stops at its first check).
  const fs::path events = dir_ / "events-eof";
  const pid_t w = spawnWorker(::getpid(), events);
  ASSERT_GT(w, 0);
  int st = 0;
  ASSERT_EQ(::waitpid(w, &st, 0), w);
  EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << "status " << st;
  EXPECT_EQ(slurp(events).find("\"status\":\"done\""), std::string::npos) << slurp(events);
  auto cp = nlohmann::json::parse(slurp(out / ".checkpoint.json"), nullptr, false);
  EXPECT_LT(cp.is_discarded() ? 0 : cp.value("frames_done", 0), 40);
  ::prctl(PR_SET_CHILD_SUBREAPER, 0);
}

// The rig is exclusive and a render runs beside a capture: of two capture jobs and a render
// job, submitted in that order, the render is done while the first capture job still runs,
// and the second capture job starts only once the first has finished.
TEST_F(RelcamdTest, ARenderRunsBesideACaptureAndTheRigIsExclusive) {
  Relcamd d(dir_);
  auto captureJob = [&](const std::string& name) {
    std::string text = relcam::test::writeCaptureJob(dir_ / "in", name, 2, 256);
    text.replace(text.find("plan: full"), 10, "plan: region:-60:60:-20:20");
    std::ofstream(dir_ / "in" / (name + ".yaml")) << text;
    return d.submit(dir_ / "in" / (name + ".yaml"));
  };
  const std::string a = captureJob("cap-a");
  const std::string b = captureJob("cap-b");
  const std::string r = d.submit(writeJob("render", smallJob("render", 4)));
  d.start({"--exit-when-idle"});
  bool overlap = false, beside = false;
  std::string a_when_r_done;
  const auto t0 = Clock::now();
  while (!d.wait(0.0) && secondsSince(t0) < 600) {
    // b before a: b starts only after a has finished, so b seen running and then a seen
    // running is a real overlap (the other order could see a's last moment and b's first).
    const std::string sb = d.status(b).value("status", "");
    const std::string sa = d.status(a).value("status", "");
    overlap = overlap || (sa == "running" && sb == "running");
    const std::string sr = d.status(r).value("status", "");
    if (sr == "running" && sa == "running") beside = true;
    if (sr == "done" && a_when_r_done.empty()) a_when_r_done = d.status(a).value("status", "");
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_EQ(d.wait(10.0), std::optional<int>(0)) << slurp(d.log());
  for (const auto& id : {a, b, r}) {
    ASSERT_EQ(d.status(id).value("status", ""), "done") << id << "\n" << slurp(d.log());
  }
  EXPECT_FALSE(overlap) << "two captures ran at once";
  EXPECT_TRUE(beside) << slurp(d.log());
  EXPECT_EQ(a_when_r_done, "running") << "the render waited for the capture job";
  const std::string log = slurp(d.log());
  EXPECT_NE(log.find("starting beside cap-a (not using the rig)"), std::string::npos) << log;
  auto result = [&](const std::string& id) {
    return nlohmann::json::parse(slurp(d.state() / "spool/done" / (id + ".result.json")), nullptr,
                                 false);
  };
  // UTC to the second: the second capture started no earlier than the first finished.
  EXPECT_GE(result(b).value("started_utc", ""), result(a).value("finished_utc", "~"));
  EXPECT_LE(result(r).value("finished_utc", "~"), result(a).value("finished_utc", ""));
}

// SIGHUP re-reads relcamd.yaml for the next job; a broken file is refused with its position
// and the old configuration stays. Jobs go into the spool directly here: `relcam submit`
// would check them against the file's new limits itself.
TEST_F(RelcamdTest, SighupReloadsTheConfigurationForTheNextJob) {
  Relcamd d(dir_);
  const std::string base = slurp(d.config());
  auto spool = [&](const std::string& name, int frames) {
    const std::string id = "20990101T000000000-000000-" + name;
    const fs::path tmp = d.state() / "spool/tmp" / (id + ".yaml");
    std::ofstream(tmp) << smallJob(name, frames);
    fs::rename(tmp, d.state() / "spool/new" / (id + ".yaml"));
    return id;
  };
  auto logHas = [&](const std::string& what, double timeout_s) {
    const auto t0 = Clock::now();
    while (secondsSince(t0) < timeout_s) {
      if (slurp(d.log()).find(what) != std::string::npos) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  };
  // From the state files: `relcam status` reads the configuration too, broken below.
  auto state = [&](const std::string& id) {
    auto j = nlohmann::json::parse(slurp(d.state() / "state" / (id + ".json")), nullptr, false);
    return j.is_object() ? j : nlohmann::json::object();
  };
  auto waitFor = [&](const std::string& id, const std::string& want) {
    const auto t0 = Clock::now();
    while (secondsSince(t0) < 60.0) {
      if (state(id).value("status", "") == want) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  };
  d.start();
  ASSERT_TRUE(logHas("ready:", 20.0)) << slurp(d.log());
  std::ofstream(d.config(), std::ios::trunc) << base << "limits: {max_frames: 3}\n";
  ASSERT_EQ(::kill(d.pid(), SIGHUP), 0);
  ASSERT_TRUE(logHas("reloaded", 20.0)) << slurp(d.log());
  const std::string four = spool("four", 4);
  ASSERT_TRUE(waitFor(four, "failed")) << slurp(d.log());
  const std::string why = state(four).value("error", "");
  EXPECT_NE(why.find("outside [1, 3]"), std::string::npos) << why;
  // A broken file: refused where it breaks, the limits of the last good one stay.
  std::ofstream(d.config(), std::ios::trunc) << base << "limits: {max_frames: 3\n";
  ASSERT_EQ(::kill(d.pid(), SIGHUP), 0);
  ASSERT_TRUE(logHas("(keeping the old configuration)", 20.0)) << slurp(d.log());
  EXPECT_TRUE(logHas("relcamd.yaml:", 1.0)) << slurp(d.log());
  const std::string three = spool("three", 3);
  ASSERT_TRUE(waitFor(three, "done")) << slurp(d.log());
  const std::string four_again = spool("four-again", 4);
  ASSERT_TRUE(waitFor(four_again, "failed")) << slurp(d.log());
  ASSERT_EQ(::kill(d.pid(), SIGTERM), 0);
  EXPECT_EQ(d.wait(30.0), std::optional<int>(0)) << slurp(d.log());
}

}  // namespace

namespace {

TEST(PlanJob, PlansTheCaptureForAJobsFrames) {
  const fs::path dir = fs::temp_directory_path() / fmt::format("relcam-plan-job-{}", ::getpid());
  fs::create_directories(dir);
  std::ofstream(dir / "front.yaml") << R"(version: 1
panorama: grid
render:
  metric: {kind: alcubierre, v: 5}
  camera: {width: 48, height: 27, fov_deg: 60}
sequence:
  frames: 2
  keyframes:
    v: [[0, 5], [1, 6]]
)";
  std::vector<std::string> args = {"relcam", "plan", (dir / "front.yaml").string(), "--json"};
  std::vector<const char*> argv;
  for (auto& a : args) argv.push_back(a.c_str());
  std::istringstream in;
  std::ostringstream out, err;
  ASSERT_EQ(relcam::cli::runCli(int(argv.size()), argv.data(), in, out, err), 0) << err.str();
  auto j = nlohmann::json::parse(out.str());
  EXPECT_EQ(j["frames"], 2);
  EXPECT_LT(j["shots"].get<int>(), j["full_sphere_shots"].get<int>());
  EXPECT_GT(j["saving"].get<double>(), 0.3);
  // A bad job file is reported with its position, exit 2.
  std::ofstream(dir / "bad.yaml") << "version: 1\npanorama: grid\nrender: {metric: {kind: warp}}\n";
  args[2] = (dir / "bad.yaml").string();
  argv.clear();
  for (auto& a : args) argv.push_back(a.c_str());
  std::ostringstream out2, err2;
  EXPECT_EQ(relcam::cli::runCli(int(argv.size()), argv.data(), in, out2, err2), 2);
  EXPECT_NE(err2.str().find("bad.yaml:3:"), std::string::npos) << err2.str();
  fs::remove_all(dir);
}

}  // namespace
