#include "formation/transport/raw_floor.h"

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>

#include "formation/transport/transport.h"
#include "formationPubSubTypes.h"

namespace formation::transport {

namespace dds = eprosima::fastdds::dds;
using eprosima::fastrtps::types::ReturnCode_t;

namespace {

std::int64_t wall_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

template <class E>
E* checked(E* entity, const std::string& what) {
  if (!entity) throw TransportError("raw floor: " + what + " failed");
  return entity;
}

/// A bare participant with one publisher and one subscriber; deletes all it made.
struct Bare {
  explicit Bare(const RawPingPongConfig& c, const char* name) {
    dds::DomainParticipantQos qos;
    qos.name(name);
    if (c.udp_only) {
      qos.transport().use_builtin_transports = false;
      qos.transport().user_transports.push_back(std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>());
    }
    participant = checked(factory()->create_participant(c.domain, qos), "create_participant");
    publisher = checked(participant->create_publisher(dds::PUBLISHER_QOS_DEFAULT), "create_publisher");
    subscriber = checked(participant->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT), "create_subscriber");
  }
  ~Bare() {
    if (participant->delete_contained_entities() != ReturnCode_t::RETCODE_OK ||
        factory()->delete_participant(participant) != ReturnCode_t::RETCODE_OK)
      std::fprintf(stderr, "raw floor: deleting the participant failed\n");
  }
  static dds::DomainParticipantFactory* factory() { return dds::DomainParticipantFactory::get_instance(); }

  template <class PubSub>
  dds::Topic* topic(const std::string& name) {
    dds::TypeSupport type(new PubSub());
    if (!participant->find_type(type.get_type_name())) {
      if (type.register_type(participant) != ReturnCode_t::RETCODE_OK)
        throw TransportError("raw floor: register_type failed");
    }
    return checked(participant->create_topic(name, type.get_type_name(), dds::TOPIC_QOS_DEFAULT), "create_topic " + name);
  }

  /// The control loop's stream writer: reliable keep-last 64, volatile, synchronous, 1 ms blocking at most.
  dds::DataWriter* writer(dds::Topic* t) {
    dds::DataWriterQos qos = dds::DATAWRITER_QOS_DEFAULT;
    qos.reliability().kind = dds::RELIABLE_RELIABILITY_QOS;
    qos.reliability().max_blocking_time = eprosima::fastrtps::Duration_t(0, 1000000);
    qos.history().kind = dds::KEEP_LAST_HISTORY_QOS;
    qos.history().depth = 64;
    qos.durability().kind = dds::VOLATILE_DURABILITY_QOS;
    qos.publish_mode().kind = dds::SYNCHRONOUS_PUBLISH_MODE;
    return checked(publisher->create_datawriter(t, qos), "create_datawriter");
  }
  /// The control loop's stream reader: best effort, keep-last 64.
  dds::DataReader* reader(dds::Topic* t, dds::DataReaderListener* l) {
    dds::DataReaderQos qos = dds::DATAREADER_QOS_DEFAULT;
    qos.reliability().kind = dds::BEST_EFFORT_RELIABILITY_QOS;
    qos.history().kind = dds::KEEP_LAST_HISTORY_QOS;
    qos.history().depth = 64;
    return checked(subscriber->create_datareader(t, qos, l), "create_datareader");
  }

  dds::DomainParticipant* participant = nullptr;
  dds::Publisher* publisher = nullptr;
  dds::Subscriber* subscriber = nullptr;
};

/// Writes back every sample it takes.
template <class T>
struct EchoListener : dds::DataReaderListener {
  dds::DataWriter* back = nullptr;
  void on_data_available(dds::DataReader* r) override {
    dds::SampleInfo info;
    while (r->take_next_sample(&sample, &info) == ReturnCode_t::RETCODE_OK)
      if (info.valid_data && !back->write(&sample))  // Fast DDS 2.x: write(void*) returns bool
        std::fprintf(stderr, "raw floor: echo write failed\n");
  }
  T sample;
};

/// Records the round trip of each echo from its header stamp.
template <class T>
struct PongListener : dds::DataReaderListener {
  void on_data_available(dds::DataReader* r) override {
    dds::SampleInfo info;
    while (r->take_next_sample(&sample, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      const double rtt_ms = static_cast<double>(wall_ns() - static_cast<std::int64_t>(sample.header().stamp_ns())) * 1e-6;
      std::lock_guard<std::mutex> lock(m);
      one_way_ms.push_back(rtt_ms / 2.0);
      echoed = sample.header().seq();
      cv.notify_one();
    }
  }
  T sample;
  std::mutex m;
  std::condition_variable cv;
  std::uint64_t echoed = 0;
  std::vector<double> one_way_ms;
};

template <class T, class PubSub>
std::vector<double> ping(Bare& b, const std::string& name, T sample, const RawPingPongConfig& c) {
  PongListener<T> pong;
  dds::DataReader* reader = b.reader(b.topic<PubSub>("bench/raw/pong/" + name), &pong);
  dds::DataWriter* writer = b.writer(b.topic<PubSub>("bench/raw/ping/" + name));
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  auto matched = [&] {
    dds::PublicationMatchedStatus w;
    dds::SubscriptionMatchedStatus r;
    return writer->get_publication_matched_status(w) == ReturnCode_t::RETCODE_OK && w.current_count > 0 &&
           reader->get_subscription_matched_status(r) == ReturnCode_t::RETCODE_OK && r.current_count > 0;
  };
  while (!matched()) {
    if (std::chrono::steady_clock::now() > until) throw TransportError("raw floor: no echo matched on " + name + " in 10 s");
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the echo's own matching, the transports opened
  const auto period = std::chrono::duration<double>(1.0 / c.rate);
  for (int i = 0; i < c.samples + 20; ++i) {  // the first 20 warm up
    if (i == 20) {
      std::lock_guard<std::mutex> lock(pong.m);
      pong.one_way_ms.clear();
    }
    sample.header().seq(static_cast<std::uint64_t>(i) + 1);
    sample.header().stamp_ns(static_cast<std::uint64_t>(wall_ns()));
    const auto sent = std::chrono::steady_clock::now();
    if (!writer->write(&sample)) std::fprintf(stderr, "raw floor: write failed\n");  // bool in Fast DDS 2.x
    std::unique_lock<std::mutex> lock(pong.m);
    pong.cv.wait_for(lock, std::chrono::milliseconds(100), [&] { return pong.echoed >= sample.header().seq(); });
    lock.unlock();
    std::this_thread::sleep_until(sent + period);
  }
  // The reader goes before its listener does.
  if (b.subscriber->delete_datareader(reader) != ReturnCode_t::RETCODE_OK)
    throw TransportError("raw floor: delete_datareader failed");
  std::lock_guard<std::mutex> lock(pong.m);
  return pong.one_way_ms;
}

}  // namespace

void raw_echo(const RawPingPongConfig& c, const std::function<bool()>& stop) {
  Bare b(c, "raw-pong");
  EchoListener<msg::VelocityCommand> commands;
  EchoListener<msg::Observations> frames;
  commands.back = b.writer(b.topic<msg::VelocityCommandPubSubType>("bench/raw/pong/command"));
  frames.back = b.writer(b.topic<msg::ObservationsPubSubType>("bench/raw/pong/observations"));
  dds::DataReader* r1 = b.reader(b.topic<msg::VelocityCommandPubSubType>("bench/raw/ping/command"), &commands);
  dds::DataReader* r2 = b.reader(b.topic<msg::ObservationsPubSubType>("bench/raw/ping/observations"), &frames);
  while (!stop()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  if (b.subscriber->delete_datareader(r1) != ReturnCode_t::RETCODE_OK ||
      b.subscriber->delete_datareader(r2) != ReturnCode_t::RETCODE_OK)
    throw TransportError("raw floor: delete_datareader failed");
}

RawPingPongResult raw_ping(const RawPingPongConfig& c) {
  Bare b(c, "raw-ping");
  msg::VelocityCommand cmd;
  cmd.robot(1);
  msg::Observations frame;
  frame.angles().resize(static_cast<std::size_t>(c.angles));
  RawPingPongResult r;
  r.command_ms = ping<msg::VelocityCommand, msg::VelocityCommandPubSubType>(b, "command", cmd, c);
  r.frame_ms = ping<msg::Observations, msg::ObservationsPubSubType>(b, "observations", frame, c);
  return r;
}

}  // namespace formation::transport
