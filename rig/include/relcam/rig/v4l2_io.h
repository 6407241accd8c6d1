#pragma once
// The V4L2 seam: the handful of system calls the V4L2 camera driver makes. Production:
// SystemV4l2Io (raw open/ioctl/mmap/poll, no libv4l2, which umockdev cannot intercept).
// Tests: FakeV4l2Device, a kernel-side model of a UVC camera.
// Calls return >= 0 on success and -errno on failure (mmap: nullptr and *err = errno).

#include <poll.h>
#include <sys/types.h>

#include <cstddef>

namespace relcam::rig {

class V4l2Io {
 public:
  virtual ~V4l2Io() = default;
  virtual int open(const char* path, int flags) = 0;
  virtual int close(int fd) = 0;
  /// Retries EINTR itself.
  virtual int ioctl(int fd, unsigned long request, void* arg) = 0;
  virtual void* mmap(std::size_t length, int fd, off_t offset, int* err) = 0;
  virtual int munmap(void* addr, std::size_t length) = 0;
  /// One descriptor; returns the number ready (0 on timeout), *revents set.
  virtual int poll(int fd, short events, short* revents, int timeout_ms) = 0;
};

class SystemV4l2Io final : public V4l2Io {
 public:
  int open(const char* path, int flags) override;
  int close(int fd) override;
  int ioctl(int fd, unsigned long request, void* arg) override;
  void* mmap(std::size_t length, int fd, off_t offset, int* err) override;
  int munmap(void* addr, std::size_t length) override;
  int poll(int fd, short events, short* revents, int timeout_ms) override;
};

}  // namespace relcam::rig
