#include "relcam/render/cpu_renderer.h"

#include <algorithm>
#include <atomic>
#include <random>
#include <thread>
#include <vector>

namespace relcam::render {

Image renderReference(const OutputCamera& camera, const ExactView& view, const Environment& env,
                      const ReferenceSettings& settings, const Progress& progress) {
  Image out(camera.width, camera.height);
  const int n = std::max(1, settings.samples_per_axis);
  const Mat3 to_world = camera.toWorld();
  std::atomic<int> next_row{0}, rows_done{0};
  auto worker = [&] {
    for (int y = next_row++; y < camera.height; y = next_row++) {
      // One generator per row: the image does not depend on the thread count.
      std::mt19937_64 rng(settings.seed * 0x9E3779B97F4A7C15ull + std::uint64_t(y));
      std::uniform_real_distribution<double> uni(0.0, 1.0);
      for (int x = 0; x < camera.width; ++x) {
        Rgba sum = Rgba::Zero();
        for (int j = 0; j < n; ++j) {
          for (int i = 0; i < n; ++i) {
            const double jx = settings.jitter ? uni(rng) : 0.5;
            const double jy = settings.jitter ? uni(rng) : 0.5;
            const auto d = camera.cameraDirection(x + (i + jx) / n, y + (j + jy) / n);
            if (!d) {
              sum += settings.no_source;
              continue;
            }
            const SourceSample s = view(to_world * *d);
            if (!s.escaped()) {
              sum += settings.no_source;
            } else if (settings.shift) {
              sum += settings.shift(env(s.direction), s.freq_ratio);
            } else {
              sum += env(s.direction);
            }
          }
        }
        sum /= float(n * n);
        std::copy(sum.data(), sum.data() + 4, out.px(x, y));
      }
      const int done = ++rows_done;
      if (progress && (done % 16 == 0 || done == camera.height)) {
        progress(double(done) / camera.height);
      }
    }
  };
  int threads = settings.threads > 0 ? settings.threads : int(std::thread::hardware_concurrency());
  threads = std::clamp(threads, 1, 64);
  std::vector<std::jthread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  return out;
}

}  // namespace relcam::render
