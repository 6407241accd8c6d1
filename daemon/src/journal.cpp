#include "relcam/daemon/journal.h"

#include <fmt/format.h>
#include <sys/stat.h>
#include <sys/uio.h>
#include <systemd/sd-journal.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstdlib>

namespace relcam::daemon {

namespace {

std::optional<std::uint64_t> decimal(std::string_view s) {
  if (s.empty() || s.front() < '0' || s.front() > '9') return std::nullopt;
  std::uint64_t v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || end != s.data() + s.size()) return std::nullopt;
  return v;
}

int clampPriority(int p) { return std::clamp(p, 0, 7); }

void writeLine(int fd, const std::string& line) {
  std::size_t off = 0;
  while (off < line.size()) {
    const ssize_t n = ::write(fd, line.data() + off, line.size() - off);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return;  // nowhere left to report it
    off += std::size_t(n);
  }
}

}  // namespace

std::optional<std::pair<std::uint64_t, std::uint64_t>> parseJournalStream(std::string_view value) {
  const auto colon = value.find(':');
  if (colon == std::string_view::npos) return std::nullopt;
  const auto dev = decimal(value.substr(0, colon));
  const auto ino = decimal(value.substr(colon + 1));
  if (!dev || !ino) return std::nullopt;
  return std::pair{*dev, *ino};
}

bool isJournalStream(int fd, const char* journal_stream) {
  if (journal_stream == nullptr || fd < 0) return false;
  const auto want = parseJournalStream(journal_stream);
  if (!want) return false;
  struct stat st {};
  if (::fstat(fd, &st) != 0) return false;
  return std::uint64_t(st.st_dev) == want->first && std::uint64_t(st.st_ino) == want->second;
}

std::vector<std::string> journalFields(const LogEntry& e) {
  std::vector<std::string> f;
  f.push_back("MESSAGE=" + (e.job_id.empty() ? e.message : e.job_id + ": " + e.message));
  f.push_back(fmt::format("PRIORITY={}", clampPriority(e.priority)));
  f.push_back("SYSLOG_IDENTIFIER=relcamd");
  if (!e.job_id.empty()) f.push_back("JOB_ID=" + e.job_id);
  if (!e.job_id.empty() && !e.stage.empty()) f.push_back("STAGE=" + e.stage);
  return f;
}

std::string stderrLine(const LogEntry& e) {
  return fmt::format("<{}>relcamd: {}{}", clampPriority(e.priority),
                     e.job_id.empty() ? "" : e.job_id + ": ", e.message);
}

Logger Logger::forStderr() {
  return Logger(isJournalStream(STDERR_FILENO, std::getenv("JOURNAL_STREAM")), STDERR_FILENO);
}

void Logger::write(const LogEntry& entry) const {
  if (journal_) {
    const std::vector<std::string> fields = journalFields(entry);
    std::vector<iovec> iov;
    iov.reserve(fields.size());
    for (const std::string& s : fields) {
      iov.push_back({const_cast<char*>(s.data()), s.size()});
    }
    if (sd_journal_sendv(iov.data(), int(iov.size())) == 0) return;
  }
  writeLine(fd_, stderrLine(entry) + "\n");
}

}  // namespace relcam::daemon
