<?xml version="1.0" encoding="UTF-8" ?>
<!-- UDPv4 only, no shared memory: for robots on separate hosts, or tests that
     model them. Use: FASTRTPS_DEFAULT_PROFILES_FILE=deploy/qos/udpv4_only.xml,
     or --profiles deploy/qos/udpv4_only.xml with the profile name below. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udpv4</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="formation_udpv4" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>udpv4</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
