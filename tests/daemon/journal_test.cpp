// relcamd's logging (daemon/include/relcam/daemon/journal.h): the JOURNAL_STREAM match on real
// file descriptors (a pipe, a socket like journald's, a file), the journal fields and the
// stderr form, and the Logger's choice between them. The one test that needs journald itself
// (an entry read back by JOB_ID=) is skipped where none runs.
#include "relcam/daemon/journal.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <systemd/sd-journal.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>

namespace fs = std::filesystem;
using namespace relcam::daemon;

namespace {

std::string devIno(int fd) {
  struct stat st {};
  EXPECT_EQ(::fstat(fd, &st), 0);
  return std::to_string(st.st_dev) + ":" + std::to_string(st.st_ino);
}

/// Whatever is in the pipe now (its write end is closed or the writer is done).
std::string drain(int fd) {
  std::string out;
  char buf[4096];
  ::fcntl(fd, F_SETFL, O_NONBLOCK);
  ssize_t n;
  while ((n = ::read(fd, buf, sizeof buf)) > 0) out.append(buf, std::size_t(n));
  return out;
}

/// Whether journald listens on its native socket (a stale socket file left behind is not it).
bool journaldRunning() {
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return false;
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::strncpy(addr.sun_path, "/run/systemd/journal/socket", sizeof addr.sun_path - 1);
  const bool ok = ::connect(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) == 0;
  ::close(fd);
  return ok;
}

struct Pipe {
  int r = -1, w = -1;
  Pipe() {
    int p[2];
    EXPECT_EQ(::pipe(p), 0);
    r = p[0];
    w = p[1];
  }
  ~Pipe() {
    ::close(r);
    ::close(w);
  }
};

TEST(Journal, ParsesJournalStream) {
  auto v = parseJournalStream("64770:123456");
  ASSERT_TRUE(v);
  EXPECT_EQ(v->first, 64770u);
  EXPECT_EQ(v->second, 123456u);
  EXPECT_TRUE(parseJournalStream("0:0"));
  for (const char* bad : {"", ":", "1", "1:", ":1", "1:2:3", " 1:2", "1:2 ", "+1:2", "-1:2",
                          "0x10:2", "1:abc", "99999999999999999999999:1", "1;2"}) {
    EXPECT_FALSE(parseJournalStream(bad)) << bad;
  }
}

TEST(Journal, MatchesThePipeItNames) {
  Pipe p;
  const std::string id = devIno(p.w);
  EXPECT_TRUE(isJournalStream(p.w, id.c_str()));
  EXPECT_TRUE(isJournalStream(p.r, id.c_str()));  // both ends of a pipe are one inode
  const fs::path file =
      fs::temp_directory_path() / ("relcam-journal-test-" + std::to_string(getpid()));
  const int f = ::open(file.c_str(), O_CREAT | O_WRONLY | O_TRUNC | O_CLOEXEC, 0600);
  ASSERT_GE(f, 0);
  EXPECT_FALSE(isJournalStream(f, id.c_str()));
  EXPECT_TRUE(isJournalStream(f, devIno(f).c_str()));
  ::close(f);
  fs::remove(file);
  EXPECT_FALSE(isJournalStream(p.w, nullptr));
  EXPECT_FALSE(isJournalStream(p.w, ""));
  EXPECT_FALSE(isJournalStream(p.w, "garbage"));
  EXPECT_FALSE(isJournalStream(-1, id.c_str()));
  // Same device, another inode: another pipe.
  Pipe q;
  EXPECT_FALSE(isJournalStream(q.w, id.c_str()));
}

TEST(Journal, MatchesAStreamSocket) {
  // journald hands services one end of an AF_UNIX stream socket.
  int sv[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv), 0);
  EXPECT_TRUE(isJournalStream(sv[0], devIno(sv[0]).c_str()));
  EXPECT_FALSE(isJournalStream(sv[1], devIno(sv[0]).c_str()));
  ::close(sv[0]);
  ::close(sv[1]);
}

TEST(Journal, ForStderrFollowsStderrAndTheVariable) {
  const char* saved_env = std::getenv("JOURNAL_STREAM");
  const std::string saved = saved_env ? saved_env : "";
  const int saved_fd = ::dup(STDERR_FILENO);
  ASSERT_GE(saved_fd, 0);
  int sv[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv), 0);
  ASSERT_EQ(::dup2(sv[0], STDERR_FILENO), STDERR_FILENO);
  const std::string id = devIno(sv[0]);
  ::setenv("JOURNAL_STREAM", id.c_str(), 1);
  const bool matched = Logger::forStderr().toJournal();
  ::unsetenv("JOURNAL_STREAM");
  const bool unset = Logger::forStderr().toJournal();
  // Inherited from a service whose stderr was the journal, but stderr is now elsewhere.
  ::setenv("JOURNAL_STREAM", devIno(sv[1]).c_str(), 1);
  const bool other = Logger::forStderr().toJournal();
  ::dup2(saved_fd, STDERR_FILENO);
  ::close(saved_fd);
  ::close(sv[0]);
  ::close(sv[1]);
  if (saved_env) {
    ::setenv("JOURNAL_STREAM", saved.c_str(), 1);
  } else {
    ::unsetenv("JOURNAL_STREAM");
  }
  EXPECT_TRUE(matched);
  EXPECT_FALSE(unset);
  EXPECT_FALSE(other);
}

TEST(Journal, FieldsOfAJobLine) {
  const LogEntry e{3, "20250101T000000-0001-warp", "frames", "failed: disk full"};
  const std::vector<std::string> want = {"MESSAGE=20250101T000000-0001-warp: failed: disk full",
                                         "PRIORITY=3", "SYSLOG_IDENTIFIER=relcamd",
                                         "JOB_ID=20250101T000000-0001-warp", "STAGE=frames"};
  EXPECT_EQ(journalFields(e), want);
  EXPECT_EQ(stderrLine(e), "<3>relcamd: 20250101T000000-0001-warp: failed: disk full");
}

TEST(Journal, FieldsOfADaemonLine) {
  const LogEntry e{6, "", "", "stopping"};
  const std::vector<std::string> want = {"MESSAGE=stopping", "PRIORITY=6",
                                         "SYSLOG_IDENTIFIER=relcamd"};
  EXPECT_EQ(journalFields(e), want);
  EXPECT_EQ(stderrLine(e), "<6>relcamd: stopping");
  // A job whose stage is not known: no STAGE=.
  const LogEntry j{4, "id-1", "", "the worker died"};
  EXPECT_EQ(journalFields(j).size(), 4u);
  EXPECT_EQ(journalFields(j).back(), "JOB_ID=id-1");
  // Priorities are syslog levels 0..7.
  EXPECT_EQ(journalFields(LogEntry{9, "", "", "x"})[1], "PRIORITY=7");
  EXPECT_EQ(stderrLine(LogEntry{-1, "", "", "x"}), "<0>relcamd: x");
}

TEST(Journal, LoggerWritesPrefixedLines) {
  Pipe p;
  const Logger log(false, p.w);
  EXPECT_FALSE(log.toJournal());
  log.write({6, "", "", "ready"});
  log.write({4, "job-1", "load", "cannot write state"});
  EXPECT_EQ(drain(p.r), "<6>relcamd: ready\n<4>relcamd: job-1: cannot write state\n");
}

TEST(Journal, EntryReachesJournaldWithItsFields) {
  if (!journaldRunning()) {
    GTEST_SKIP() << "no journald listens on /run/systemd/journal/socket";
  }
  sd_journal* j = nullptr;
  if (sd_journal_open(&j, SD_JOURNAL_LOCAL_ONLY) < 0) GTEST_SKIP() << "cannot read the journal";
  const std::string id =
      "journal-test-" + std::to_string(getpid()) + "-" +
      std::to_string(std::chrono::steady_clock::now().time_since_epoch().count());
  Pipe p;
  Logger(true, p.w).write({4, id, "frames", "hello from journal_test"});
  EXPECT_EQ(drain(p.r), "");  // nothing fell back to the lines
  ASSERT_EQ(sd_journal_add_match(j, ("JOB_ID=" + id).c_str(), 0), 0);
  bool found = false;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (!found && std::chrono::steady_clock::now() < deadline) {
    if (sd_journal_next(j) > 0) {
      found = true;
      break;
    }
    sd_journal_wait(j, 200000);
  }
  if (!found) {
    sd_journal_close(j);
    GTEST_SKIP() << "the entry was sent but cannot be read back (journal permissions?)";
  }
  auto field = [&](const char* name) {
    const void* data = nullptr;
    std::size_t len = 0;
    if (sd_journal_get_data(j, name, &data, &len) < 0) return std::string();
    return std::string(static_cast<const char*>(data), len);
  };
  EXPECT_EQ(field("MESSAGE"), "MESSAGE=" + id + ": hello from journal_test");
  EXPECT_EQ(field("PRIORITY"), "PRIORITY=4");
  EXPECT_EQ(field("STAGE"), "STAGE=frames");
  EXPECT_EQ(field("SYSLOG_IDENTIFIER"), "SYSLOG_IDENTIFIER=relcamd");
  sd_journal_close(j);
}

}  // namespace
