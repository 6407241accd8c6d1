#include "relcam/rig/v4l2_io.h"

#include <fcntl.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <unistd.h>

#include <cerrno>

namespace relcam::rig {

namespace {
/// Video4Linux character devices (Documentation/admin-guide/devices.txt: 81 char).
constexpr unsigned kVideoMajor = 81;
}  // namespace

int SystemV4l2Io::open(const char* path, int flags) {
  // Only a video device is opened: the path comes from a job's configuration, and opening some
  // other device can act by itself (a watchdog, a tape drive, a serial line's modem lines).
  struct stat before {};
  if (::stat(path, &before) < 0) return -errno;
  if (!S_ISCHR(before.st_mode) || ::major(before.st_rdev) != kVideoMajor) return -ENOTTY;
  const int fd = ::open(path, flags | O_CLOEXEC);
  if (fd < 0) return -errno;
  struct stat after {};
  if (::fstat(fd, &after) < 0 || !S_ISCHR(after.st_mode) || after.st_rdev != before.st_rdev) {
    ::close(fd);
    return -ENOTTY;  // replaced between the check and the open
  }
  return fd;
}

int SystemV4l2Io::close(int fd) { return ::close(fd) < 0 ? -errno : 0; }

int SystemV4l2Io::ioctl(int fd, unsigned long request, void* arg) {
  for (;;) {
    if (::ioctl(fd, request, arg) >= 0) return 0;
    if (errno != EINTR) return -errno;
  }
}

void* SystemV4l2Io::mmap(std::size_t length, int fd, off_t offset, int* err) {
  void* p = ::mmap(nullptr, length, PROT_READ | PROT_WRITE, MAP_SHARED, fd, offset);
  if (p == MAP_FAILED) {
    *err = errno;
    return nullptr;
  }
  return p;
}

int SystemV4l2Io::munmap(void* addr, std::size_t length) {
  return ::munmap(addr, length) < 0 ? -errno : 0;
}

int SystemV4l2Io::poll(int fd, short events, short* revents, int timeout_ms) {
  pollfd p{fd, events, 0};
  for (;;) {
    const int r = ::poll(&p, 1, timeout_ms);
    if (r >= 0) {
      *revents = p.revents;
      return r;
    }
    if (errno != EINTR) return -errno;
  }
}

}  // namespace relcam::rig
