#include "relcam/common/process.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <poll.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <random>

extern char** environ;

namespace relcam {

Expected<int> runProgram(const std::vector<std::string>& args, bool quiet) {
  if (args.empty()) return fail(ErrorCode::kInvalidArgument, "runProgram: no program");
  std::vector<std::string> copy = args;
  std::vector<char*> argv;
  for (std::string& a : copy) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  if (quiet) {
    posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
  }
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    return fail(ErrorCode::kUnsupported, fmt::format("cannot run {}", args[0]), rc);
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (!WIFEXITED(status)) return 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
  return WEXITSTATUS(status);
}

Expected<ProgramOutput> runProgramCapture(const std::vector<std::string>& args,
                                          std::size_t max_bytes) {
  if (args.empty()) return fail(ErrorCode::kInvalidArgument, "runProgramCapture: no program");
  std::vector<std::string> copy = args;
  std::vector<char*> argv;
  for (std::string& a : copy) argv.push_back(a.data());
  argv.push_back(nullptr);
  // [0]: the child's stdout, [1]: its stderr; [i][0] read end, [i][1] write end.
  std::array<std::array<int, 2>, 2> pipes{{{-1, -1}, {-1, -1}}};
  for (auto& p : pipes) {
    if (pipe2(p.data(), O_CLOEXEC) != 0) {
      const int e = errno;
      for (auto& q : pipes) {
        for (int fd : q) {
          if (fd >= 0) close(fd);
        }
      }
      return fail(ErrorCode::kIo, "runProgramCapture: pipe", e);
    }
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_adddup2(&actions, pipes[0][1], 1);
  posix_spawn_file_actions_adddup2(&actions, pipes[1][1], 2);
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  close(pipes[0][1]);
  close(pipes[1][1]);
  if (rc != 0) {
    close(pipes[0][0]);
    close(pipes[1][0]);
    return fail(ErrorCode::kUnsupported, fmt::format("cannot run {}", args[0]), rc);
  }
  ProgramOutput result;
  std::array<std::string*, 2> sinks = {&result.out, &result.err};
  std::array<int, 2> fds = {pipes[0][0], pipes[1][0]};
  std::array<char, 65536> buf{};
  while (fds[0] >= 0 || fds[1] >= 0) {
    std::array<pollfd, 2> pfd{};
    std::array<int, 2> which{};
    nfds_t n = 0;
    for (int i = 0; i < 2; ++i) {
      if (fds[i] < 0) continue;
      which[n] = i;
      pfd[n++] = pollfd{fds[i], POLLIN, 0};
    }
    if (poll(pfd.data(), n, -1) < 0) {
      if (errno == EINTR) continue;
      break;
    }
    for (nfds_t j = 0; j < n; ++j) {
      if (pfd[j].revents == 0) continue;
      const int i = which[j];
      const ssize_t r = read(fds[i], buf.data(), buf.size());
      if (r > 0) {
        sinks[i]->append(buf.data(), std::min(std::size_t(r), max_bytes - sinks[i]->size()));
      } else if (r == 0 || errno != EINTR) {
        close(fds[i]);
        fds[i] = -1;
      }
    }
  }
  for (int fd : fds) {
    if (fd >= 0) close(fd);
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  result.status =
      WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
  return result;
}

std::filesystem::path temporarySibling(const std::filesystem::path& path,
                                       const std::string& suffix) {
  const std::filesystem::path dir = path.has_parent_path() ? path.parent_path() : ".";
  std::random_device rd;
  return dir / fmt::format(".{}.tmp-{:08x}{}", path.filename().string(), rd(), suffix);
}

}  // namespace relcam
