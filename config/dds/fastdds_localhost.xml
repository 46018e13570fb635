<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile that keeps every DDS socket on the loopback interface (127.0.0.1).
     ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST only limits where discovery is *sent*; without
     this whitelist the participants still listen on every interface (0.0.0.0).
     Use: export FASTRTPS_DEFAULT_PROFILES_FILE=config/dds/fastdds_localhost.xml (README). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="loopback_only" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>loopback_udp</transport_id>
        <transport_id>shm</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
