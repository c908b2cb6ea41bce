// libFuzzer target: the live view's Foxglove client-message handling
// (view::foxglove::Session) on arbitrary text, several messages per input
// (split at NUL). Expected: every reply is a JSON status message, the
// subscriptions stay within the limit and name only advertised channels.
// Anything else (a crash, an exception, a sanitizer report) is a finding.
#include <cstdint>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <string_view>

#include "formation/view/foxglove.h"

using namespace formation::view;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::set<std::uint32_t> channels = {1, 2, 3, 4, 5, 6, 7, 8};
  foxglove::Session session(channels);
  std::string_view rest(reinterpret_cast<const char*>(data), size);
  while (true) {
    const std::size_t cut = rest.find('\0');
    for (const std::string& reply : session.handle(rest.substr(0, cut))) {
      const auto j = nlohmann::json::parse(reply, nullptr, false);
      if (j.is_discarded() || j.value("op", "") != "status" || !j.contains("message")) std::abort();
    }
    if (session.subscription_count() > foxglove::kMaxSubscriptions) std::abort();
    for (std::uint32_t c = 0; c < 16; ++c)
      if (!channels.count(c) && session.subscribed(c)) std::abort();
    if (cut == std::string_view::npos) break;
    rest.remove_prefix(cut + 1);
  }
  return 0;
}
