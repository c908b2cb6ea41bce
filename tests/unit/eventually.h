#pragma once
// For tests of DDS in one process: waiting for discovery and delivery.

#include <chrono>
#include <thread>

namespace formation::test {

/// Polls p every 5 ms until it holds (true) or `seconds` [wall] pass (false).
template <class Pred>
bool eventually(Pred p, double seconds) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!p()) {
    if (std::chrono::steady_clock::now() > until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}

}  // namespace formation::test
