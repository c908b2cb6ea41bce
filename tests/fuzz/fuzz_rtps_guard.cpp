// libFuzzer target: the RTPS guard (formation::rtps::inspect) on arbitrary
// datagrams. Expected: it never reads outside the datagram (ASan), and what it
// admits it admits again (no state); a datagram it admits has the RTPS header.
// Anything else (a crash, a sanitizer report) is a finding.
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "formation/rtps/guard.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // A copy of exactly `size` bytes: ASan catches a read one past its end.
  const std::vector<std::uint8_t> datagram(data, data + size);
  const auto r = formation::rtps::inspect(datagram.data(), datagram.size());
  if (r != formation::rtps::inspect(datagram.data(), datagram.size())) std::abort();
  if (r == formation::rtps::Refusal::kAdmitted && (size < 20 || std::memcmp(data, "RTPS", 4) != 0)) std::abort();
  return 0;
}
