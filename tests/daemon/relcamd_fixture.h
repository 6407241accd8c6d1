// relcamd under test as a process (tests/daemon): its own state directory and configuration,
// start, wait, SIGKILL with the orphan check, and the relcam CLI in-process against it.
#pragma once

#include <fcntl.h>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "relcam/daemon/cli.h"
#include "relcam/daemon/spool.h"
#include "test_util.h"

extern char** environ;

namespace fs = std::filesystem;

namespace relcam::test {

using Clock = std::chrono::steady_clock;

inline double secondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

/// relcamd under test: its own state directory and configuration.
class Relcamd {
 public:
  /// Input roots: the repository's data/, DIR/in and `extra_roots`.
  explicit Relcamd(const fs::path& dir, const std::vector<fs::path>& extra_roots = {}) : dir_(dir) {
    fs::create_directories(dir_);
    std::string roots = fmt::format("{}, {}", (fs::path(RELCAM_SOURCE_DIR) / "data").string(),
                                    (dir_ / "in").string());
    for (const auto& r : extra_roots) roots += ", " + r.string();
    std::ofstream(dir_ / "relcamd.yaml") << fmt::format(
        "state_dir: {}\ninput_roots: [{}]\nthreads: 1\n", (dir_ / "state").string(), roots);
    fs::create_directories(dir_ / "in");
    // The spool exists once relcamd has run (systemd's StateDirectory=); `relcam submit`
    // refuses a missing one.
    EXPECT_TRUE(relcam::daemon::Spool::open(state(), true));
  }
  ~Relcamd() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  fs::path config() const { return dir_ / "relcamd.yaml"; }
  fs::path state() const { return dir_ / "state"; }
  fs::path log() const { return dir_ / "relcamd.log"; }
  pid_t pid() const { return pid_; }

  void start(std::vector<std::string> extra = {}, std::vector<std::string> env = {}) {
    exit_.reset();
    std::vector<std::string> args = {std::string(RELCAM_BINARY_DIR) + "/relcamd", "--config",
                                     config().string()};
    args.insert(args.end(), extra.begin(), extra.end());
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    std::vector<std::string> envs;
    for (char** e = environ; *e; ++e) {
      const std::string s(*e);
      if (!s.starts_with("NOTIFY_SOCKET=") && !s.starts_with("WATCHDOG_")) envs.push_back(s);
    }
    envs.insert(envs.end(), env.begin(), env.end());
    envs.push_back(tag());
    std::vector<char*> envp;
    for (auto& e : envs) envp.push_back(e.data());
    envp.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 2, log().c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
    ASSERT_EQ(posix_spawn(&pid_, argv[0], &fa, nullptr, argv.data(), envp.data()), 0);
    posix_spawn_file_actions_destroy(&fa);
  }
  /// Waits for exit; returns the exit code (or -signal), or nullopt on timeout.
  /// Once reaped, the same exit code again (never waitpid(-1): that would reap anyone's child).
  std::optional<int> wait(double timeout_s) {
    if (pid_ <= 0) return exit_;
    const auto t0 = Clock::now();
    do {
      int st = 0;
      const pid_t r = ::waitpid(pid_, &st, WNOHANG);
      if (r == pid_) {
        pid_ = -1;
        exit_ = WIFEXITED(st) ? WEXITSTATUS(st) : -WTERMSIG(st);
        return exit_;
      }
      if (timeout_s > 0) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    } while (secondsSince(t0) < timeout_s);
    return std::nullopt;
  }
  /// SIGKILL to relcamd; then waits (up to 5 s) for every process it left (its worker dies
  /// with it, PR_SET_PDEATHSIG) and returns those still alive: none, or an orphan.
  std::set<int> kill9() {
    // Never kill(-1) or kill(0): only the relcamd this object started and has not reaped.
    if (pid_ <= 0) return {};
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
    pid_ = -1;
    std::set<int> left = survivors();
    for (int i = 0; i < 2500 && !left.empty(); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
      left = survivors();
    }
    return left;
  }
  /// Live processes started by this object's relcamds, found by the tag each start puts in
  /// their environment (a worker inherits it, an orphaned one too).
  std::set<int> survivors() const {
    std::set<int> out;
    const std::string tag = this->tag();
    for (const auto& e : fs::directory_iterator("/proc")) {
      const std::string name = e.path().filename().string();
      if (name.empty() || name.find_first_not_of("0123456789") != std::string::npos) continue;
      const int pid = std::atoi(name.c_str());
      if (pid == pid_ || !alive(pid)) continue;
      const std::string env = slurp(e.path() / "environ");
      for (std::size_t at = 0; at < env.size();) {
        const std::size_t end = std::min(env.find('\0', at), env.size());
        if (env.compare(at, end - at, tag) == 0) out.insert(pid);
        at = end + 1;
      }
    }
    return out;
  }
  std::string tag() const { return "RELCAM_TEST_TAG=" + dir_.string(); }
  static bool alive(int pid) {
    std::ifstream stat(fmt::format("/proc/{}/stat", pid));
    std::string s;
    if (!std::getline(stat, s)) return false;
    const auto close = s.rfind(')');
    return close != std::string::npos && close + 2 < s.size() && s[close + 2] != 'Z';
  }

  /// relcam CLI in-process.
  int cli(std::vector<std::string> args, std::string* out_text = nullptr,
          std::string* err_text = nullptr) {
    std::vector<std::string> all = {"relcam"};
    all.insert(all.end(), args.begin(), args.end());
    all.push_back("--config");
    all.push_back(config().string());
    std::vector<const char*> argv;
    for (auto& a : all) argv.push_back(a.c_str());
    std::istringstream in;
    std::ostringstream out, err;
    const int rc = relcam::cli::runCli(int(argv.size()), argv.data(), in, out, err);
    if (out_text) *out_text = out.str();
    if (err_text) *err_text = err.str();
    if (rc != 0 && !err_text) std::cerr << "relcam " << args[0] << ": " << err.str();
    return rc;
  }
  std::string submit(const fs::path& job) {
    std::string out;
    EXPECT_EQ(cli({"submit", job.string()}, &out), 0);
    while (!out.empty() && out.back() == '\n') out.pop_back();
    return out;
  }
  nlohmann::json status(const std::string& id) {
    std::string out;
    if (cli({"status", id, "--json"}, &out) != 0) return {};
    return nlohmann::json::parse(out, nullptr, false);
  }
  bool waitFor(const std::string& id, const std::string& want, double timeout_s) {
    const auto t0 = Clock::now();
    while (secondsSince(t0) < timeout_s) {
      if (status(id).value("status", "") == want) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }

 private:
  fs::path dir_;
  pid_t pid_ = -1;
  std::optional<int> exit_;
};

class RelcamdTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           fmt::format("relcamd-test-{}-{}", ::getpid(),
                       ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }
  fs::path writeJob(const std::string& name, const std::string& text) {
    const fs::path p = dir_ / (name + ".yaml");
    std::ofstream(p) << text;
    return p;
  }
  fs::path dir_;
};

}  // namespace relcam::test
