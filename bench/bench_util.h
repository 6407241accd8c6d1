#pragma once
// Helpers shared by the benchmarks: medians, CSV to Markdown, the machine's name.
#include <algorithm>
#include <chrono>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace relcam::bench {

/// Milliseconds since `t0` on the steady clock.
inline double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

inline double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

/// Markdown table rows from CSV text: the header line is skipped, at most `columns` fields kept.
inline std::string csvToMarkdownRows(const std::string& csv, std::size_t columns) {
  std::istringstream in(csv);
  std::string line, out;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::stringstream fields(line);
    std::string field, row = "|";
    for (std::size_t k = 0; k < columns && std::getline(fields, field, ','); ++k) {
      row += " " + field + " |";
    }
    out += row + "\n";
  }
  return out;
}

inline std::string machine() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  }
  return "unknown CPU";
}

}  // namespace relcam::bench
