#pragma once
// Private to formation_transport: Fast DDS's UDPv4 transport with the RTPS
// guard (formation/rtps/guard.h) between its sockets and the participant's
// receiver. A datagram the guard refuses is counted and never reaches Fast DDS.

#include <fastdds/rtps/transport/ChainingTransport.h>
#include <fastdds/rtps/transport/ChainingTransportDescriptor.h>

#include <memory>

#include "formation/rtps/guard.h"

namespace formation::transport {

struct GuardedTransportDescriptor : public eprosima::fastdds::rtps::ChainingTransportDescriptor {
  GuardedTransportDescriptor(std::shared_ptr<eprosima::fastdds::rtps::TransportDescriptorInterface> low_level,
                             std::shared_ptr<rtps::Counters> counters, rtps::Limits limits)
      : ChainingTransportDescriptor(std::move(low_level)), counters(std::move(counters)), limits(limits) {}
  eprosima::fastdds::rtps::TransportInterface* create_transport() const override;

  std::shared_ptr<rtps::Counters> counters;  ///< shared with the Participant that reports them
  rtps::Limits limits;
};

class GuardedTransport : public eprosima::fastdds::rtps::ChainingTransport {
 public:
  explicit GuardedTransport(const GuardedTransportDescriptor& d)
      : ChainingTransport(d), descriptor_(d) {}

  eprosima::fastdds::rtps::TransportDescriptorInterface* get_configuration() override { return &descriptor_; }

  bool send(eprosima::fastrtps::rtps::SenderResource* low, const eprosima::fastrtps::rtps::octet* buffer,
            std::uint32_t size, eprosima::fastrtps::rtps::LocatorsIterator* begin,
            eprosima::fastrtps::rtps::LocatorsIterator* end,
            const std::chrono::steady_clock::time_point& timeout) override {
    return low->send(buffer, size, begin, end, timeout);
  }

  void receive(eprosima::fastdds::rtps::TransportReceiverInterface* next, const eprosima::fastrtps::rtps::octet* buffer,
               std::uint32_t size, const eprosima::fastrtps::rtps::Locator_t& local,
               const eprosima::fastrtps::rtps::Locator_t& remote) override {
    const rtps::Refusal r = rtps::inspect(buffer, size, descriptor_.limits);
    descriptor_.counters->count(r);
    if (r == rtps::Refusal::kAdmitted) next->OnDataReceived(buffer, size, local, remote);
  }

 private:
  GuardedTransportDescriptor descriptor_;  ///< its counters and limits too
};

inline eprosima::fastdds::rtps::TransportInterface* GuardedTransportDescriptor::create_transport() const {
  return new GuardedTransport(*this);
}

}  // namespace formation::transport
