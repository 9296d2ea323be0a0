<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile: UDPv4 on 127.0.0.1 only, no shared-memory transport, no data-sharing.
     Use with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT (the LOCALHOST range makes rmw_fastrtps
     replace the transports and SHM comes back). See docs/ros_setup.md. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_lo</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="udp_only" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>udp_lo</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="dw" is_default_profile="true">
    <qos><data_sharing><kind>OFF</kind></data_sharing></qos>
  </data_writer>
  <data_reader profile_name="dr" is_default_profile="true">
    <qos><data_sharing><kind>OFF</kind></data_sharing></qos>
  </data_reader>
</profiles>
