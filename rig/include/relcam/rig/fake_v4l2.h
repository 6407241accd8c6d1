#pragma once
// A UVC camera as the kernel presents it, behind V4l2Io: QUERYCAP, S_FMT/G_FMT (adjusting to
// the nearest supported mode, as drivers do), manual controls with UVC's ordering rules (the
// absolute exposure is EACCES while auto exposure is on, the white-balance temperature while
// auto white balance is on), MMAP buffers (REQBUFS, QUERYBUF, mmap, QBUF, DQBUF with EAGAIN
// on a non-blocking descriptor), STREAMON/OFF, and frames produced on the injected Clock every
// frame interval with start-of-exposure monotonic timestamps. Faults: unplug (ENODEV, poll
// POLLERR|POLLHUP, open ENOENT), stall (no frames), corrupt frames (ERROR flag, empty, truncated
// JPEG). Every S_CTRL is logged in order.

#include <linux/videodev2.h>

#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "relcam/rig/clock.h"
#include "relcam/rig/v4l2_io.h"

namespace relcam::rig {

class FakeV4l2Device final : public V4l2Io {
 public:
  struct Mode {
    std::uint32_t pixelformat;  ///< V4L2_PIX_FMT_MJPEG or V4L2_PIX_FMT_YUYV
    std::uint32_t width, height;
  };
  enum class Corruption { kErrorFlag, kEmpty, kTruncated };
  /// Frame bytes for frame `sequence` in `mode` (default: a JPEG or YUYV gradient that encodes
  /// the sequence number in its brightness).
  using Generator = std::function<std::vector<std::uint8_t>(std::uint64_t sequence, const Mode&)>;

  FakeV4l2Device(Clock& clock, std::string path,
                 std::vector<Mode> modes = {{V4L2_PIX_FMT_MJPEG, 640, 480},
                                            {V4L2_PIX_FMT_MJPEG, 1280, 720},
                                            {V4L2_PIX_FMT_YUYV, 640, 480}},
                 Clock::Duration frame_interval = std::chrono::milliseconds(33));

  int open(const char* path, int flags) override;
  int close(int fd) override;
  int ioctl(int fd, unsigned long request, void* arg) override;
  void* mmap(std::size_t length, int fd, off_t offset, int* err) override;
  int munmap(void* addr, std::size_t length) override;
  int poll(int fd, short events, short* revents, int timeout_ms) override;

  void unplug();
  void replug();
  void stall(bool stalled);
  void corruptNext(int n, Corruption kind);
  void setGenerator(Generator g);

  [[nodiscard]] std::vector<std::uint32_t> controlLog() const;
  [[nodiscard]] int opens() const;
  [[nodiscard]] int controlValue(std::uint32_t id) const;
  [[nodiscard]] bool streaming() const;
  [[nodiscard]] int openFds() const;

 private:
  struct Buffer {
    std::vector<std::uint8_t> data;
    std::uint32_t bytesused = 0;
    std::uint32_t flags = 0;
    std::uint32_t sequence = 0;
    Clock::TimePoint timestamp{};
    bool queued = false;
    bool done = false;
  };
  struct Control {
    int value, min, max;
  };

  int ioctlLocked(unsigned long request, void* arg);
  void pumpLocked();
  [[nodiscard]] Clock::TimePoint nextFrameEndLocked() const;
  std::vector<std::uint8_t> frameBytesLocked(std::uint64_t seq);

  Clock& clock_;
  std::string path_;
  std::vector<Mode> modes_;
  Clock::Duration interval_;
  mutable std::mutex mutex_;
  Generator generator_;
  bool plugged_ = true;
  bool stalled_ = false;
  int corrupt_left_ = 0;
  Corruption corruption_ = Corruption::kErrorFlag;
  std::set<int> fds_;
  int next_fd_ = 100;
  int opens_ = 0;
  Mode mode_;
  std::map<std::uint32_t, Control> controls_;
  std::vector<std::uint32_t> control_log_;
  std::vector<Buffer> buffers_;
  std::vector<std::size_t> done_order_;  ///< completed buffer indices, oldest first
  bool streaming_ = false;
  Clock::TimePoint stream_start_{};
  std::uint64_t next_frame_ = 0;
};

}  // namespace relcam::rig
