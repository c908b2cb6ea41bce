#include "view_server.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <map>
#include <mutex>
#include <vector>
#include <websocketpp/config/asio_no_tls.hpp>
#include <websocketpp/server.hpp>

#include "formation/view/channels.h"
#include "formation/view/foxglove.h"
#include "formation/view/scene.h"
#include "formation/view/view_model.h"
#include "view_assets.h"

namespace formation::view_service {
namespace {

namespace fg = view::foxglove;
namespace pb = ::formation::proto;
using Server = websocketpp::server<websocketpp::config::asio>;
using Hdl = websocketpp::connection_hdl;
using SteadyTime = std::chrono::steady_clock::time_point;

/// The page's own stream: the view model's frames as JSON text messages.
constexpr const char* kPageSubprotocol = "formation.view.v1";

std::vector<fg::Channel> make_channels() {
  std::vector<fg::Channel> out;
  for (const auto& c : view::channel_specs())
    out.push_back(fg::Channel{c.id, c.topic, c.schema->full_name(), fg::schema_of(c.schema)});
  return out;
}

std::int64_t wall_now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

struct Client {
  bool foxglove = false;
  std::unique_ptr<fg::Session> session;
  std::uint64_t cursor = 0;              ///< page: the history sent so far
  std::optional<SteadyTime> slow_since;  ///< above the send limit since
  bool closing = false;
};

struct Queued {
  std::uint32_t channel;
  std::uint64_t log_ns;
  std::string payload;
};

}  // namespace

std::optional<std::string> ServerConfig::validate() const {
  if (port < 0 || port > 65535) return "--port must be in [0, 65535] (got " + std::to_string(port) + ")";
  if (!(frame_rate >= 1 && frame_rate <= 100)) return "--frame-rate must be in [1, 100] per second";
  if (send_limit < 65536) return "send_limit must be >= 64 KiB";
  if (!(slow_close > 0)) return "slow_close must be > 0 s";
  if (socket_send_buffer < 4096) return "socket_send_buffer must be >= 4 KiB";
  boost::system::error_code ec;
  boost::asio::ip::make_address(bind, ec);
  if (ec) return "--bind " + bind + ": not an IP address (e.g. 127.0.0.1, or 0.0.0.0 for every interface)";
  return std::nullopt;
}

struct ViewServer::Impl {
  explicit Impl(const ServerConfig& c) : cfg(c), channels(make_channels()) {
    if (auto e = cfg.validate()) throw std::invalid_argument(*e);
    for (const auto& ch : channels) channel_ids.insert(ch.id);
    server.clear_access_channels(websocketpp::log::alevel::all);
    server.clear_error_channels(websocketpp::log::elevel::all);
    server.init_asio();
    server.set_reuse_addr(true);
    server.set_max_message_size(fg::kMaxClientMessage);
    server.set_max_http_body_size(fg::kMaxClientMessage);
    server.set_validate_handler([this](Hdl h) { return on_validate(h); });
    server.set_open_handler([this](Hdl h) { on_open(h); });
    server.set_close_handler([this](Hdl h) { on_gone(h); });
    server.set_fail_handler([this](Hdl h) { on_gone(h); });
    server.set_http_handler([this](Hdl h) { on_http(h); });
    // A small kernel buffer per client, so that one that stops reading is seen
    // by the send queue (get_buffered_amount) within seconds, not megabytes later.
    server.set_socket_init_handler([this](Hdl, boost::asio::ip::tcp::socket& s) {
      websocketpp::lib::asio::error_code ec;
      s.set_option(boost::asio::socket_base::send_buffer_size(cfg.socket_send_buffer), ec);
      s.set_option(boost::asio::ip::tcp::no_delay(true), ec);
    });
    server.set_message_handler([this](Hdl h, Server::message_ptr m) { on_message(h, m); });
    websocketpp::lib::asio::error_code aec;
    const auto address = boost::asio::ip::make_address(cfg.bind, aec);
    websocketpp::lib::error_code ec;
    server.listen(boost::asio::ip::tcp::endpoint(address, static_cast<unsigned short>(cfg.port)), ec);
    if (ec)
      throw std::runtime_error("view: cannot listen on " + cfg.bind + ":" + std::to_string(cfg.port) + ": " +
                               ec.message());
    server.start_accept(ec);
    if (ec) throw std::runtime_error("view: cannot accept on " + cfg.bind + ": " + ec.message());
    bound_port = server.get_local_endpoint(aec).port();
  }

  bool on_validate(Hdl h) {
    auto con = server.get_con_from_hdl(h);
    for (const auto& p : con->get_requested_subprotocols()) {
      if (p == fg::kSubprotocol || p == kPageSubprotocol) {
        con->select_subprotocol(p);
        return true;
      }
    }
    ++refused;
    con->set_status(websocketpp::http::status_code::bad_request);
    con->set_body(std::string("WebSocket subprotocol: this server speaks ") + fg::kSubprotocol + " (Foxglove) and " +
                  kPageSubprotocol + " (its web page)\n");
    return false;
  }

  void on_open(Hdl h) {
    auto con = server.get_con_from_hdl(h);
    Client c;
    c.foxglove = con->get_subprotocol() == fg::kSubprotocol;
    if (c.foxglove) {
      c.session = std::make_unique<fg::Session>(channel_ids);
      websocketpp::lib::error_code ec;
      server.send(h, fg::server_info(cfg.name, cfg.name + "-" + std::to_string(wall_now_ns())),
                  websocketpp::frame::opcode::text, ec);
      server.send(h, fg::advertise(channels), websocketpp::frame::opcode::text, ec);
    }
    spdlog::info("view: {} client connected from {}", c.foxglove ? "Foxglove" : "page", con->get_remote_endpoint());
    clients.emplace(h, std::move(c));
    update_counts();
  }

  void on_gone(Hdl h) {
    if (clients.erase(h)) {
      update_wanted();
      update_counts();
    }
  }

  void on_message(Hdl h, Server::message_ptr m) {
    auto it = clients.find(h);
    if (it == clients.end() || !it->second.foxglove) return;  // the page sends nothing that matters
    std::vector<std::string> replies;
    if (m->get_opcode() != websocketpp::frame::opcode::text)
      replies.push_back(fg::status(
          fg::Level::kError, "binary client messages (client publish) are not offered: no clientPublish capability"));
    else
      replies = it->second.session->handle(m->get_payload());
    for (const auto& r : replies) {
      ++errors_sent;
      send(h, it->second, r, websocketpp::frame::opcode::text);
    }
    update_wanted();
  }

  void on_http(Hdl h) {
    auto con = server.get_con_from_hdl(h);
    const std::string resource = con->get_resource();
    const std::string path = resource.substr(0, resource.find('?'));
    con->append_header("Cache-Control", "no-store");
    if (con->get_request().get_method() != "GET") {
      con->set_status(websocketpp::http::status_code::method_not_allowed);
      con->set_body("only GET\n");
      return;
    }
    if (path == "/" || path == "/index.html") {
      con->append_header("Content-Type", "text/html; charset=utf-8");
      con->set_body(assets::kIndexHtml);
    } else if (path == "/view.js") {
      con->append_header("Content-Type", "text/javascript; charset=utf-8");
      con->set_body(assets::kViewJs);
    } else if (path == "/favicon.ico") {
      con->set_status(websocketpp::http::status_code::no_content);
      return;
    } else if (path == "/state.json") {
      std::lock_guard<std::mutex> lock(model_mutex);
      std::uint64_t none = model.last_seq();  // the state, without the past
      con->append_header("Content-Type", "application/json");
      con->set_body(model.frame_json(&none, wall_now_ns()));
    } else {
      con->set_status(websocketpp::http::status_code::not_found);
      con->set_body("not found: " + path + " (the view serves /, /view.js, /state.json and its WebSocket)\n");
      return;
    }
    con->set_status(websocketpp::http::status_code::ok);
  }

  /// Sends unless the client is too far behind (then drops, and closes it once
  /// it has been so for slow_close).
  void send(Hdl h, Client& c, const std::string& data, websocketpp::frame::opcode::value op) {
    if (c.closing) return;
    websocketpp::lib::error_code ec;
    auto con = server.get_con_from_hdl(h, ec);
    if (ec) return;
    if (con->get_buffered_amount() > cfg.send_limit) {
      ++dropped;
      const auto now = std::chrono::steady_clock::now();
      if (!c.slow_since) c.slow_since = now;
      if (std::chrono::duration<double>(now - *c.slow_since).count() > cfg.slow_close) {
        c.closing = true;
        ++closed_slow;
        spdlog::warn("view: closing {}: it has not read its messages for {} s", con->get_remote_endpoint(),
                     cfg.slow_close);
        server.close(h, websocketpp::close::status::policy_violation, "not reading", ec);
      }
      return;
    }
    c.slow_since.reset();
    server.send(h, data, op, ec);
  }

  void update_wanted() {
    std::array<bool, view::kChannelEnd> w{};
    for (const auto& [h, c] : clients)
      if (c.foxglove)
        for (std::uint32_t ch = view::kSceneChannel; ch < view::kChannelEnd; ++ch)
          w[ch] = w[ch] || c.session->subscribed(ch);
    for (std::uint32_t ch = 0; ch < view::kChannelEnd; ++ch) wanted[ch] = w[ch];
  }

  void update_counts() {
    std::uint64_t pages = 0, fox = 0;
    for (const auto& [h, c] : clients) (c.foxglove ? fox : pages)++;
    page_clients = pages;
    foxglove_clients = fox;
  }

  void queue(std::uint32_t channel, std::uint64_t log_ns, const google::protobuf::Message& m) {
    if (!wanted[channel]) return;
    std::lock_guard<std::mutex> lock(queue_mutex);
    pending.push_back({channel, log_ns, m.SerializeAsString()});
  }

  void ingest(const pb::RecordEntry& e, std::int64_t wall_ns) {
    {
      std::lock_guard<std::mutex> lock(model_mutex);
      model.ingest(e, wall_ns);
    }
    const auto s = view::channel_sample(e);
    if (!s) return;
    const auto log_ns = static_cast<std::uint64_t>(s->stamp->stamp_ns());
    queue(s->channel, log_ns, *s->sample);
  }

  /// Every 20 ms: the queued Foxglove messages; at the frame rate: the page
  /// frames and the scene.
  void tick() {
    std::vector<Queued> batch;
    {
      std::lock_guard<std::mutex> lock(queue_mutex);
      batch.swap(pending);
    }
    for (auto& [h, c] : clients) {
      if (!c.foxglove) continue;
      for (const Queued& q : batch)
        for (std::uint32_t sub : c.session->subscriptions_of(q.channel)) {
          send(h, c, fg::message_data(sub, q.log_ns, q.payload), websocketpp::frame::opcode::binary);
          ++messages_sent;
        }
    }
    const auto now = std::chrono::steady_clock::now();
    if (now >= next_frame) {
      // On a fixed grid: a tick that comes late does not push every later
      // frame back (the rate would fall to the tick's multiple); one that is
      // more than a period late starts the grid again rather than bursting.
      const auto period = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
          std::chrono::duration<double>(1.0 / cfg.frame_rate));
      next_frame += period;
      if (next_frame <= now) next_frame = now + period;
      const std::int64_t wall = wall_now_ns();
      std::string scene, tf;
      {
        std::lock_guard<std::mutex> lock(model_mutex);
        for (auto& [h, c] : clients)
          if (!c.foxglove) {
            send(h, c, model.frame_json(&c.cursor, wall), websocketpp::frame::opcode::text);
            ++frames_sent;
          }
        if (wanted[view::kSceneChannel]) {
          view::scene_update(model, wall, &scene_msg);
          scene = scene_msg.SerializeAsString();
        }
        if (wanted[view::kTfChannel]) tf = view::transforms_of(model, wall).SerializeAsString();
      }
      // The frame's Foxglove messages: the 3D scene and the robots' frames.
      for (const auto& [channel, payload] :
           {std::pair{view::kSceneChannel, &scene}, std::pair{view::kTfChannel, &tf}}) {
        if (payload->empty()) continue;
        for (auto& [h, c] : clients)
          if (c.foxglove)
            for (std::uint32_t sub : c.session->subscriptions_of(channel)) {
              send(h, c, fg::message_data(sub, static_cast<std::uint64_t>(wall), *payload),
                   websocketpp::frame::opcode::binary);
              ++messages_sent;
            }
      }
    }
    if (!stopping) arm();
  }

  /// The next tick: in 20 ms while a Foxglove client takes the record's
  /// channels (their messages' batching), or at the next frame if sooner.
  void arm() {
    const auto until_frame =
        std::chrono::duration_cast<std::chrono::milliseconds>(next_frame - std::chrono::steady_clock::now()).count();
    bool streams = false;
    for (std::uint32_t ch = view::kPoseChannel; ch < view::kChannelEnd; ++ch) streams = streams || wanted[ch];
    const long delay = std::clamp<long>(until_frame, 1, streams ? 20 : 1000);
    server.set_timer(delay, [this](const websocketpp::lib::error_code& ec) {
      if (!ec) tick();
    });
  }

  ServerConfig cfg;
  std::vector<fg::Channel> channels;
  std::set<std::uint32_t> channel_ids;
  Server server;
  int bound_port = 0;
  std::map<Hdl, Client, std::owner_less<Hdl>> clients;  ///< the server thread's only
  std::mutex model_mutex;
  view::ViewModel model;
  std::mutex queue_mutex;
  std::vector<Queued> pending;
  std::array<std::atomic<bool>, view::kChannelEnd> wanted{};
  SteadyTime next_frame{};
  ::foxglove::SceneUpdate scene_msg;  ///< reused frame to frame (under model_mutex)
  std::atomic<bool> stopping{false};
  std::atomic<std::uint64_t> page_clients{0}, foxglove_clients{0}, frames_sent{0}, messages_sent{0}, dropped{0},
      closed_slow{0}, refused{0}, errors_sent{0};
};

ViewServer::ViewServer(const ServerConfig& config) : impl_(std::make_unique<Impl>(config)) {}
ViewServer::~ViewServer() = default;

int ViewServer::port() const { return impl_->bound_port; }

void ViewServer::run() {
  impl_->arm();
  impl_->server.run();
}

void ViewServer::stop() {
  Impl* i = impl_.get();
  i->stopping = true;
  boost::asio::post(i->server.get_io_service(), [i] {
    websocketpp::lib::error_code ec;
    i->server.stop_listening(ec);
    for (auto& [h, c] : i->clients) i->server.close(h, websocketpp::close::status::going_away, "view stopping", ec);
    // Let the close frames go out, then end run().
    i->server.set_timer(300, [i](const websocketpp::lib::error_code&) { i->server.stop(); });
  });
}

void ViewServer::ingest(const pb::RecordEntry& entry, std::int64_t wall_ns) { impl_->ingest(entry, wall_ns); }

bool ViewServer::wanted(const std::string& channel_topic) const {
  for (const auto& c : impl_->channels)
    if (c.topic == channel_topic) return impl_->wanted[c.id];
  return false;
}

std::uint32_t ViewServer::max_follower() const {
  std::lock_guard<std::mutex> lock(impl_->model_mutex);
  return impl_->model.max_follower();
}

ServerStats ViewServer::stats() const {
  const Impl& i = *impl_;
  return {i.page_clients, i.foxglove_clients, i.frames_sent, i.messages_sent,
          i.dropped,      i.closed_slow,      i.refused,     i.errors_sent};
}

}  // namespace formation::view_service
