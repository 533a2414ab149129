<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS participant profile that keeps DDS on this host: UDPv4 bound to the loopback
  interface only (interfaceWhiteList 127.0.0.1) plus shared memory, instead of the builtin
  transports on every interface. tray_transport.ros.environment sets FASTRTPS_DEFAULT_PROFILES_FILE to
  this file for every process the project starts (tests, benches, the demo); leave it unset
  on nodes that must be reached from other hosts.

  Why: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST only stops a participant from announcing itself
  beyond loopback; it still listens on every interface and answers unicast discovery from a
  host that names this machine's address in its ROS_STATIC_PEERS, which can then publish to
  its topics and call its services (test/system/test_network_isolation.py shows both).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>tray_transport_loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>tray_transport_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="tray_transport_loopback_only" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>tray_transport_loopback_udp</transport_id>
        <transport_id>tray_transport_shm</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
