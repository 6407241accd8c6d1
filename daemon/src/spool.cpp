#include "relcam/daemon/spool.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <ctime>
#include <random>

#include "relcam/common/atomic_file.h"

namespace relcam::daemon {

namespace fs = std::filesystem;

namespace {
constexpr const char* kSubdirs[] = {"spool/tmp",    "spool/new",    "spool/cur", "spool/done",
                                    "spool/failed", "spool/cancel", "state",     "logs"};

const char* placeDir(JobPlace p) {
  switch (p) {
    case JobPlace::kNew: return "spool/new";
    case JobPlace::kCur: return "spool/cur";
    case JobPlace::kDone: return "spool/done";
    case JobPlace::kFailed: return "spool/failed";
  }
  return "spool/new";
}

Error sysError(const std::string& what, int err) {
  return Error{ErrorCode::kIo, fmt::format("{}: {}", what, std::strerror(err)), err};
}

void syncDir(const fs::path& d) {
  const int fd = ::open(d.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

std::string newId(std::string_view name) {
  using namespace std::chrono;
  const auto now = system_clock::now();
  const std::time_t t = system_clock::to_time_t(now);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%S", &tm);
  const auto ms = duration_cast<milliseconds>(now.time_since_epoch()).count() % 1000;
  std::random_device rd;
  return fmt::format("{}{:03d}-{:06x}-{}", stamp, int(ms), rd() & 0xffffff, name);
}
}  // namespace

std::string_view jobPlaceName(JobPlace p) {
  switch (p) {
    case JobPlace::kNew: return "queued";
    case JobPlace::kCur: return "running";
    case JobPlace::kDone: return "done";
    case JobPlace::kFailed: return "failed";
  }
  return "?";
}

Expected<Spool> Spool::open(const fs::path& state_dir, bool create) {
  for (const char* sub : kSubdirs) {
    const fs::path d = state_dir / sub;
    std::error_code ec;
    if (create) fs::create_directories(d, ec);
    if (ec || !fs::is_directory(d)) {
      return fail(
          ErrorCode::kIo,
          fmt::format("spool directory {} {}", d.string(),
                      ec ? ec.message() : std::string("does not exist (is relcamd set up?)")),
          ec ? ec.value() : ENOENT);
    }
  }
  return Spool(state_dir);
}

fs::path Spool::jobFile(const SpoolEntry& e) const {
  return root_ / placeDir(e.place) / (e.id + ".yaml");
}
fs::path Spool::resultFile(const SpoolEntry& e) const {
  return root_ / placeDir(e.place) / (e.id + ".result.json");
}
fs::path Spool::stateFile(std::string_view id) const {
  return root_ / "state" / (std::string(id) + ".json");
}
fs::path Spool::logFile(std::string_view id) const {
  return root_ / "logs" / (std::string(id) + ".log");
}

Expected<std::string> Spool::submit(std::string_view text, std::string_view name) const {
  const std::string id = newId(name);
  const fs::path tmp = root_ / "spool/tmp" / (id + ".yaml");
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0640);
  if (fd < 0) return std::unexpected(sysError("cannot create " + tmp.string(), errno));
  std::size_t off = 0;
  while (off < text.size()) {
    const ssize_t n = ::write(fd, text.data() + off, text.size() - off);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      return std::unexpected(sysError("cannot write " + tmp.string(), err));
    }
    off += std::size_t(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    return std::unexpected(sysError("cannot sync " + tmp.string(), err));
  }
  const fs::path dst = root_ / "spool/new" / (id + ".yaml");
  if (::rename(tmp.c_str(), dst.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    return std::unexpected(sysError("cannot move the job into " + dst.parent_path().string(), err));
  }
  syncDir(dst.parent_path());
  return id;
}

std::vector<std::string> Spool::ids(JobPlace place) const {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(root_ / placeDir(place), ec)) {
    const std::string f = e.path().filename().string();
    if (f.size() > 5 && f.ends_with(".yaml") && f.front() != '.')
      out.push_back(f.substr(0, f.size() - 5));
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<SpoolEntry> Spool::list() const {
  std::vector<SpoolEntry> out;
  for (JobPlace p : {JobPlace::kNew, JobPlace::kCur, JobPlace::kDone, JobPlace::kFailed}) {
    for (auto& id : ids(p)) out.push_back({std::move(id), p});
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.id < b.id; });
  return out;
}

std::optional<SpoolEntry> Spool::find(std::string_view id_or_prefix) const {
  std::optional<SpoolEntry> hit;
  for (auto& e : list()) {
    if (e.id == id_or_prefix) return e;
    // A unique prefix, or the job's name (the part after the second '-').
    const auto dash = e.id.find('-', e.id.find('-') + 1);
    const bool by_name = dash != std::string::npos && e.id.substr(dash + 1) == id_or_prefix;
    if (e.id.starts_with(id_or_prefix) || by_name) {
      if (hit) return std::nullopt;  // ambiguous
      hit = e;
    }
  }
  return hit;
}

Expected<void> Spool::claim(std::string_view id) const {
  const fs::path from = root_ / "spool/new" / (std::string(id) + ".yaml");
  const fs::path to = root_ / "spool/cur" / (std::string(id) + ".yaml");
  if (::rename(from.c_str(), to.c_str()) != 0) {
    return std::unexpected(sysError("cannot claim " + std::string(id), errno));
  }
  syncDir(to.parent_path());
  return {};
}

Expected<void> Spool::finish(std::string_view id, JobPlace from, bool ok,
                             const nlohmann::json& result) const {
  const SpoolEntry dst{std::string(id), ok ? JobPlace::kDone : JobPlace::kFailed};
  if (auto w = writeFileAtomic(resultFile(dst), result.dump(2) + "\n"); !w) return w;
  const fs::path src = root_ / placeDir(from) / (std::string(id) + ".yaml");
  if (::rename(src.c_str(), jobFile(dst).c_str()) != 0) {
    return std::unexpected(sysError(
        "cannot move " + std::string(id) + " to " + std::string(placeDir(dst.place)), errno));
  }
  syncDir(jobFile(dst).parent_path());
  return {};
}

Expected<void> Spool::requestCancel(std::string_view id) const {
  return writeFileAtomic(root_ / "spool/cancel" / std::string(id), std::string_view());
}

std::vector<std::string> Spool::cancelRequests() const {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(root_ / "spool/cancel", ec)) {
    const std::string f = e.path().filename().string();
    if (!f.empty() && f.front() != '.') out.push_back(f);
  }
  return out;
}

void Spool::clearCancel(std::string_view id) const {
  std::error_code ec;
  fs::remove(root_ / "spool/cancel" / std::string(id), ec);
}

void Spool::cleanTmp(double max_age_s) const {
  std::error_code ec;
  const auto now = fs::file_time_type::clock::now();
  for (const auto& e : fs::directory_iterator(root_ / "spool/tmp", ec)) {
    std::error_code ec2;
    const auto t = fs::last_write_time(e.path(), ec2);
    if (!ec2 && std::chrono::duration<double>(now - t).count() > max_age_s)
      fs::remove(e.path(), ec2);
  }
}

Expected<void> writeState(const fs::path& path, const nlohmann::json& state) {
  return writeFileAtomic(path, state.dump() + "\n");
}

Expected<nlohmann::json> readState(const fs::path& path) {
  auto text = readFile(path, 1u << 20);
  if (!text) return std::unexpected(text.error());
  auto j = nlohmann::json::parse(*text, nullptr, false);
  if (j.is_discarded()) {
    return fail(ErrorCode::kCorrupt, fmt::format("{}: not valid JSON", path.string()));
  }
  return j;
}

}  // namespace relcam::daemon
