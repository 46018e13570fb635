<?xml version="1.0" encoding="UTF-8" ?>
<!-- A participant that speaks UDP through one interface address only (no shared memory):
     the tests put a host's non-loopback address in place of ADDRESS to play a remote peer. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>one_interface_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>ADDRESS</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="one_interface" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>one_interface_udp</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
