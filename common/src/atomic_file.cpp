#include "relcam/common/atomic_file.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>

#include <cerrno>
#include <fstream>
#include <random>

namespace relcam {
namespace {

Expected<void> writeAll(int fd, const std::byte* data, std::size_t size, const std::string& name) {
  while (size > 0) {
    const ssize_t n = ::write(fd, data, size);
    if (n < 0) {
      if (errno == EINTR) continue;
      return fail(ErrorCode::kIo, fmt::format("cannot write {}", name), errno);
    }
    data += n;
    size -= static_cast<std::size_t>(n);
  }
  return {};
}

}  // namespace

Expected<void> writeFileAtomic(const std::filesystem::path& path,
                               std::span<const std::byte> bytes) {
  const std::filesystem::path dir = path.has_parent_path() ? path.parent_path() : ".";
  std::random_device rd;
  const std::string tmp_name =
      fmt::format("{}/.{}.tmp-{:08x}", dir.string(), path.filename().string(), rd());
  const int fd = ::open(tmp_name.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) {
    return fail(ErrorCode::kIo, fmt::format("cannot create temporary file {}", tmp_name), errno);
  }
  auto cleanup = [&](Error e) -> Expected<void> {
    ::close(fd);
    ::unlink(tmp_name.c_str());
    return std::unexpected(std::move(e));
  };
  if (auto r = writeAll(fd, bytes.data(), bytes.size(), tmp_name); !r) return cleanup(r.error());
  if (::fsync(fd) != 0) {
    return cleanup(Error{ErrorCode::kIo, fmt::format("cannot flush {}", tmp_name), errno});
  }
  if (::close(fd) != 0) {
    ::unlink(tmp_name.c_str());
    return fail(ErrorCode::kIo, fmt::format("cannot close {}", tmp_name), errno);
  }
  if (::rename(tmp_name.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp_name.c_str());
    return fail(ErrorCode::kIo, fmt::format("cannot rename {} to {}", tmp_name, path.string()),
                err);
  }
  // Make the rename itself durable.
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
  return {};
}

Expected<void> writeFileAtomic(const std::filesystem::path& path, std::string_view text) {
  return writeFileAtomic(path, std::span<const std::byte>(
                                   reinterpret_cast<const std::byte*>(text.data()), text.size()));
}

Expected<std::string> readFile(const std::filesystem::path& path, std::size_t max_bytes) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) {
    return fail(ErrorCode::kIo, fmt::format("cannot open {}: {}", path.string(), ec.message()));
  }
  if (size > max_bytes) {
    return fail(
        ErrorCode::kInvalidArgument,
        fmt::format("{} is {} bytes, more than the limit of {}", path.string(), size, max_bytes));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return fail(ErrorCode::kIo, fmt::format("cannot open {}", path.string()), errno);
  std::string data(size, '\0');
  in.read(data.data(), static_cast<std::streamsize>(size));
  if (static_cast<std::size_t>(in.gcount()) != size) {
    return fail(ErrorCode::kIo, fmt::format("short read from {}", path.string()));
  }
  return data;
}

}  // namespace relcam
