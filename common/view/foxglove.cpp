#include "formation/view/foxglove.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/descriptor.pb.h>

#include <functional>
#include <optional>
#include <nlohmann/json.hpp>

namespace formation::view::foxglove {

std::string server_info(const std::string& name, const std::string& session_id) {
  return nlohmann::json{{"op", "serverInfo"},
                        {"name", name},
                        {"capabilities", nlohmann::json::array()},
                        {"supportedEncodings", {"protobuf"}},
                        {"metadata", nlohmann::json::object()},
                        {"sessionId", session_id}}
      .dump();
}

std::string advertise(const std::vector<Channel>& channels) {
  nlohmann::json list = nlohmann::json::array();
  for (const Channel& c : channels)
    list.push_back({{"id", c.id},
                    {"topic", c.topic},
                    {"encoding", "protobuf"},
                    {"schemaName", c.schema_name},
                    {"schema", c.schema},
                    {"schemaEncoding", "protobuf"}});
  return nlohmann::json{{"op", "advertise"}, {"channels", list}}.dump();
}

std::string status(Level level, const std::string& message) {
  // dump with replacement: a client's bytes quoted back may not be UTF-8.
  return nlohmann::json{{"op", "status"}, {"level", static_cast<int>(level)}, {"message", message}}.dump(
      -1, ' ', false, nlohmann::json::error_handler_t::replace);
}

std::string message_data(std::uint32_t subscription, std::uint64_t log_time_ns, std::string_view payload) {
  std::string out;
  out.reserve(13 + payload.size());
  out.push_back('\x01');
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((subscription >> (8 * i)) & 0xff));
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((log_time_ns >> (8 * i)) & 0xff));
  out.append(payload);
  return out;
}

std::string base64(std::string_view bytes) {
  static constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const std::uint32_t n = (static_cast<std::uint8_t>(bytes[i]) << 16) |
                            (static_cast<std::uint8_t>(bytes[i + 1]) << 8) | static_cast<std::uint8_t>(bytes[i + 2]);
    for (int s = 18; s >= 0; s -= 6) out.push_back(kAlphabet[(n >> s) & 63]);
  }
  if (const std::size_t rest = bytes.size() - i; rest > 0) {
    std::uint32_t n = static_cast<std::uint8_t>(bytes[i]) << 16;
    if (rest == 2) n |= static_cast<std::uint8_t>(bytes[i + 1]) << 8;
    out.push_back(kAlphabet[(n >> 18) & 63]);
    out.push_back(kAlphabet[(n >> 12) & 63]);
    out.push_back(rest == 2 ? kAlphabet[(n >> 6) & 63] : '=');
    out.push_back('=');
  }
  return out;
}

std::string file_descriptor_set(const google::protobuf::Descriptor* d) {
  google::protobuf::FileDescriptorSet set;
  std::set<std::string> added;
  std::function<void(const google::protobuf::FileDescriptor*)> add = [&](const google::protobuf::FileDescriptor* f) {
    if (!added.insert(f->name()).second) return;
    for (int i = 0; i < f->dependency_count(); ++i) add(f->dependency(i));
    f->CopyTo(set.add_file());
  };
  add(d->file());
  return set.SerializeAsString();
}

std::string schema_of(const google::protobuf::Descriptor* d) { return base64(file_descriptor_set(d)); }

namespace {

/// j as an unsigned 32-bit integer, or nullopt if it is none (another type, negative, too large).
std::optional<std::uint32_t> as_uint32(const nlohmann::json& j) {
  if (!j.is_number_integer() || j.get<std::int64_t>() < 0 || j.get<std::int64_t>() > 0xffffffffLL) return std::nullopt;
  return j.get<std::uint32_t>();
}

/// A field that must be an unsigned 32-bit integer: its value, or an error naming it.
bool uint32_field(const nlohmann::json& j, const char* key, std::uint32_t* out, std::string* why) {
  auto it = j.find(key);
  if (it == j.end()) {
    *why = std::string("no \"") + key + "\"";
    return false;
  }
  const auto v = as_uint32(*it);
  if (!v) {
    *why = std::string("\"") + key + "\" must be an unsigned 32-bit integer";
    return false;
  }
  *out = *v;
  return true;
}

std::string shown(std::string_view s) {
  constexpr std::size_t kShown = 60;
  std::string q(s.substr(0, kShown));
  return "\"" + q + (s.size() > kShown ? "...\"" : "\"");
}

}  // namespace

std::vector<std::string> Session::handle(std::string_view text) {
  std::vector<std::string> out;
  auto error = [&](const std::string& m) { out.push_back(status(Level::kError, m)); };
  if (text.size() > kMaxClientMessage) {
    error("message of " + std::to_string(text.size()) + " bytes: longer than " + std::to_string(kMaxClientMessage));
    return out;
  }
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    error("not JSON: " + shown(text));
    return out;
  }
  if (!j.is_object() || !j.contains("op") || !j["op"].is_string()) {
    error("a client message is a JSON object with a string \"op\": " + shown(text));
    return out;
  }
  const std::string op = j["op"].get<std::string>();
  if (op == "subscribe") {
    auto it = j.find("subscriptions");
    if (it == j.end() || !it->is_array()) {
      error("subscribe: \"subscriptions\" must be an array");
      return out;
    }
    for (const auto& s : *it) {
      std::uint32_t id = 0, channel = 0;
      std::string why;
      if (!s.is_object()) {
        error("subscribe: each subscription is an object {id, channelId}");
        continue;
      }
      if (!uint32_field(s, "id", &id, &why) || !uint32_field(s, "channelId", &channel, &why)) {
        error("subscribe: " + why);
        continue;
      }
      if (!channels_.count(channel)) {
        error("subscribe: channel " + std::to_string(channel) + " does not exist");
        continue;
      }
      if (subscriptions_.count(id)) {
        error("subscribe: subscription id " + std::to_string(id) + " is already in use");
        continue;
      }
      if (subscriptions_.size() >= kMaxSubscriptions) {
        error("subscribe: at most " + std::to_string(kMaxSubscriptions) + " subscriptions per client");
        break;
      }
      subscriptions_[id] = channel;
    }
    return out;
  }
  if (op == "unsubscribe") {
    auto it = j.find("subscriptionIds");
    if (it == j.end() || !it->is_array()) {
      error("unsubscribe: \"subscriptionIds\" must be an array");
      return out;
    }
    for (const auto& s : *it) {
      const auto id = as_uint32(s);
      if (!id) {
        error("unsubscribe: a subscription id must be an unsigned 32-bit integer");
        continue;
      }
      if (subscriptions_.erase(*id) == 0) error("unsubscribe: no subscription " + std::to_string(*id));
    }
    return out;
  }
  static const std::map<std::string, std::string> kCapability = {
      {"advertise", "clientPublish"},           {"unadvertise", "clientPublish"},
      {"getParameters", "parameters"},          {"setParameters", "parameters"},
      {"subscribeParameterUpdates", "parametersSubscribe"},
      {"unsubscribeParameterUpdates", "parametersSubscribe"},
      {"subscribeConnectionGraph", "connectionGraph"},
      {"unsubscribeConnectionGraph", "connectionGraph"},
      {"fetchAsset", "assets"},                 {"callService", "services"}};
  if (auto c = kCapability.find(op); c != kCapability.end()) {
    error(op + ": not offered (this server does not advertise the \"" + c->second + "\" capability)");
    return out;
  }
  error("unknown op " + shown(op));
  return out;
}

std::vector<std::uint32_t> Session::subscriptions_of(std::uint32_t channel) const {
  std::vector<std::uint32_t> ids;
  for (const auto& [id, c] : subscriptions_)
    if (c == channel) ids.push_back(id);
  return ids;
}

bool Session::subscribed(std::uint32_t channel) const {
  for (const auto& [id, c] : subscriptions_)
    if (c == channel) return true;
  return false;
}

}  // namespace formation::view::foxglove
