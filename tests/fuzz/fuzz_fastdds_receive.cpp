// libFuzzer targets: the receive path of the Fast DDS library the product links
// (Debian's libfastrtps 2.9). Built twice: fuzz_fastdds_receive hands the
// library what the project's RTPS guard admits, as every participant of the
// product receives (its finding would be a datagram that passes the guard and
// still breaks the library: CI runs it); fuzz_fastdds_receive_raw
// (FORMATION_FUZZ_RAW) hands it every input, to find the library's own bugs
// (its findings, minimized, are in tests/fuzz/findings/ with what mitigates them).
//
// Upstream's own fuzz_processCDRMsg harness builds a MessageReceiver on a null
// participant; Debian's library is built with DDS Security, whose
// MessageReceiver constructor reads its participant, so that does not work
// here. Instead this harness makes one real participant (DomainParticipant,
// UDPv4 on loopback only, domain kDomain) whose only transport is a chaining
// transport that keeps the library's own receiver (ReceiverResource, which
// calls MessageReceiver::processCDRMsg) and drops everything the network
// brings and everything the participant would send. Each input is handed to
// that receiver as one datagram from kRemote, on the fuzzer's thread: the
// library's full RTPS parser and, for what parses, its discovery and
// reader/writer state, on a live RTPSParticipantImpl.
//
// The library is not instrumented: the fuzzer sees no coverage inside it and
// ASan does not see its out-of-bounds reads. What it finds are crashes
// (SIGSEGV, aborts), hangs (-timeout) and memory growth (-rss_limit_mb). For a
// map of the inputs' RTPS structure the harness first reads each with the
// guard (instrumented): inputs with new submessage
// kinds, flags and lengths are new coverage, so the corpus grows towards
// varied RTPS instead of staying at a few bytes.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/rtps/transport/ChainingTransport.h>
#include <fastdds/rtps/transport/ChainingTransportDescriptor.h>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <mutex>
#include <thread>

#include "formation/rtps/guard.h"

namespace {

namespace dds = eprosima::fastdds::dds;
namespace rtps = eprosima::fastdds::rtps;
using eprosima::fastrtps::rtps::Locator_t;
using eprosima::fastrtps::rtps::octet;

#ifdef FORMATION_FUZZ_RAW
constexpr bool kGuarded = false;
#else
constexpr bool kGuarded = true;
#endif
constexpr std::uint32_t kDomain = 231;  // the fuzz step runs alone; the test suite's domains are lower
constexpr std::uint16_t kUnicastPort = 7400 + 250 * kDomain + 10;  // participant 0's metatraffic unicast

class Capture;

struct CaptureDescriptor : public rtps::ChainingTransportDescriptor {
  explicit CaptureDescriptor(std::shared_ptr<rtps::TransportDescriptorInterface> low)
      : ChainingTransportDescriptor(std::move(low)) {}
  rtps::TransportInterface* create_transport() const override;
  mutable Capture* transport = nullptr;  // owned by the participant
};

// Keeps the first receiver the library hands it; passes nothing on and sends nothing.
class Capture : public rtps::ChainingTransport {
 public:
  explicit Capture(const CaptureDescriptor& d) : ChainingTransport(d), descriptor_(d) {}

  rtps::TransportDescriptorInterface* get_configuration() override { return &descriptor_; }

  bool send(eprosima::fastrtps::rtps::SenderResource*, const octet*, std::uint32_t,
            eprosima::fastrtps::rtps::LocatorsIterator*, eprosima::fastrtps::rtps::LocatorsIterator*,
            const std::chrono::steady_clock::time_point&) override {
    return true;  // isolated: a discovered fake peer gets nothing
  }

  void receive(rtps::TransportReceiverInterface* next, const octet*, std::uint32_t, const Locator_t& local,
               const Locator_t&) override {
    std::lock_guard<std::mutex> lock(mutex_);
    if (receiver_ == nullptr) {
      receiver_ = next;
      local_ = local;
      captured_.notify_all();
    }
  }

  /// The library's receiver of the unicast port and its locator, once a datagram reached it; false after `wait`.
  bool await(std::chrono::seconds wait, rtps::TransportReceiverInterface*& receiver, Locator_t& local) {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!captured_.wait_for(lock, wait, [&] { return receiver_ != nullptr; })) return false;
    receiver = receiver_;
    local = local_;
    return true;
  }

 private:
  CaptureDescriptor descriptor_;
  std::mutex mutex_;
  std::condition_variable captured_;
  rtps::TransportReceiverInterface* receiver_ = nullptr;
  Locator_t local_;
};

rtps::TransportInterface* CaptureDescriptor::create_transport() const {
  transport = new Capture(*this);
  return transport;
}

struct Harness {
  rtps::TransportReceiverInterface* receiver = nullptr;
  Locator_t local;
  Locator_t remote;
};

[[noreturn]] void fail(const char* what) {
  std::fprintf(stderr, "fuzz_fastdds_receive: %s\n", what);
  std::exit(2);
}

Harness make_harness() {
  auto udp = std::make_shared<rtps::UDPv4TransportDescriptor>();
  udp->interfaceWhiteList = {"127.0.0.1"};
  auto capture = std::make_shared<CaptureDescriptor>(udp);
  dds::DomainParticipantQos qos;
  qos.name("fuzz_fastdds_receive");
  qos.transport().use_builtin_transports = false;
  qos.transport().user_transports.push_back(capture);
  qos.wire_protocol().participant_id = 0;
  auto* participant = dds::DomainParticipantFactory::get_instance()->create_participant(kDomain, qos);
  if (participant == nullptr || capture->transport == nullptr) fail("no participant on domain 231");
  // One datagram to the unicast port: its receiver is then known.
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(kUnicastPort);
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  Harness h;
  for (int attempt = 0; attempt < 50 && h.receiver == nullptr; ++attempt) {
    const char knock[] = "knock";
    ::sendto(fd, knock, sizeof knock, 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
    capture->transport->await(std::chrono::seconds(0), h.receiver, h.local);
    if (h.receiver == nullptr) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ::close(fd);
  if (h.receiver == nullptr) fail("the participant's unicast port 65160 received nothing in 5 s");
  h.remote.kind = LOCATOR_KIND_UDPv4;
  h.remote.port = 7411;
  h.remote.address[12] = 127;
  h.remote.address[15] = 2;
  return h;  // the participant lives as long as the process
}

}  // namespace

// The library frees its readers' statistics part through a type of another
// size when the participant is deleted at exit (RTPSReader::~RTPSReader,
// libfastrtps 2.9.1): not on the receive path, and not this harness's to fix.
extern "C" const char* __asan_default_options() { return "new_delete_type_mismatch=0"; }

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const Harness h = make_harness();
  if (size > 65500) return 0;  // more than a UDP datagram holds
  const bool admitted = formation::rtps::inspect(data, size) == formation::rtps::Refusal::kAdmitted;
  if (kGuarded && !admitted) return 0;
  h.receiver->OnDataReceived(data, static_cast<std::uint32_t>(size), h.local, h.remote);
  return 0;
}
