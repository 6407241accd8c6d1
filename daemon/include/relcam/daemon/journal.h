#pragma once
// relcamd's log lines: to the journal with fields when stderr is the journal's stream, else to
// stderr with sd-daemon(3) priority prefixes.
//
// Under systemd, relcamd's stderr is a stream socket to journald and JOURNAL_STREAM holds that
// socket's "DEVICE:INODE" (decimal, systemd.exec(5)). The variable alone proves nothing (a
// process started by a service inherits it with another stderr), so stderr's fstat must match
// it. Then each line is a native entry (sd_journal_sendv(3)) with
//   MESSAGE=            "JOB_ID: message" for a job's line, else "message"
//   PRIORITY=           syslog(3) level: 3 error, 4 warning, 6 info
//   SYSLOG_IDENTIFIER=  relcamd
//   JOB_ID=             the job's id, for a job's line
//   STAGE=              the job's stage (load, frames, movie, done) where known
// so that `journalctl JOB_ID=ID` picks out one job. Otherwise (a terminal, a file, a test's
// pipe, or the journal refusing an entry) the line is "<PRIORITY>relcamd: JOB_ID: message".
// (sd_journal_sendv itself drops an entry silently when journald's socket is missing.)

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace relcam::daemon {

/// One log line.
struct LogEntry {
  int priority = 6;     ///< syslog(3) level 0..7 (clamped)
  std::string job_id;   ///< empty: not about a job
  std::string stage;    ///< the job's stage; empty where not known
  std::string message;  ///< one line
};

/// JOURNAL_STREAM's value "DEVICE:INODE" (both decimal) as numbers; nullopt unless exactly so.
[[nodiscard]] std::optional<std::pair<std::uint64_t, std::uint64_t>> parseJournalStream(
    std::string_view value);

/// Whether `fd` is the stream that `journal_stream` (JOURNAL_STREAM's value, nullptr when the
/// variable is unset) names: its device and inode (fstat(2)) are the ones given.
[[nodiscard]] bool isJournalStream(int fd, const char* journal_stream);

/// The journal fields of an entry, each "NAME=value", in the order of the list above.
[[nodiscard]] std::vector<std::string> journalFields(const LogEntry& entry);

/// The stderr form of an entry, without the newline: "<6>relcamd: JOB_ID: message".
[[nodiscard]] std::string stderrLine(const LogEntry& entry);

/// Writes entries to the journal or as prefixed lines to a file descriptor.
class Logger {
 public:
  /// relcamd's: the journal when stderr is JOURNAL_STREAM's stream, else stderr.
  [[nodiscard]] static Logger forStderr();
  /// `journal`: native entries (a refused one falls back to its line on `fd`); else lines.
  Logger(bool journal, int fd) : journal_(journal), fd_(fd) {}

  [[nodiscard]] bool toJournal() const { return journal_; }
  void write(const LogEntry& entry) const;

 private:
  bool journal_ = false;
  int fd_ = 2;
};

}  // namespace relcam::daemon
