// Test helper: the same write from several threads at once (the bindings release the GIL
// while writing, so Python threads may save one path together).
#pragma once

#include <exception>
#include <functional>
#include <string>
#include <thread>
#include <vector>

namespace gdpnet::testing {

/// Runs `write` `writes` times on each of `threads` threads; per thread, the message of the
/// first exception it threw ("" when none).
inline std::vector<std::string> write_concurrently(int threads, int writes, const std::function<void()>& write) {
  std::vector<std::string> errors(static_cast<size_t>(threads));
  std::vector<std::thread> writers;
  for (int t = 0; t < threads; ++t)
    writers.emplace_back([&, t] {
      for (int i = 0; i < writes && errors[size_t(t)].empty(); ++i) {
        try {
          write();
        } catch (const std::exception& e) {
          errors[size_t(t)] = e.what();
        }
      }
    });
  for (auto& w : writers) w.join();
  return errors;
}

}  // namespace gdpnet::testing
