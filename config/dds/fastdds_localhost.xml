<?xml version="1.0" encoding="UTF-8" ?>
<!-- rlga_ros: DDS on this machine only (Fast DDS 2.14 under rmw_fastrtps_cpp, ROS 2 Jazzy).

     Loaded through FASTRTPS_DEFAULT_PROFILES_FILE (Fast DDS 2.x; FASTDDS_DEFAULT_PROFILES_FILE for 3.x),
     which scripts/ros_env.sh, rlga launch, the test fixtures and .ci/run set, together with
     ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT: "LOCALHOST" would make rmw_fastrtps add a
     0.0.0.0:0 metatraffic locator, i.e. two extra listening UDP sockets on 0.0.0.0 and on the LAN
     address (rmw_fastrtps_shared_cpp/src/participant.cpp). docs/TOPICS.md, "DDS on loopback only".

     - shared memory carries the data between processes of this machine;
     - UDPv4 is whitelisted to 127.0.0.1: every socket is bound to the loopback address;
     - no multicast (an explicit metatraffic unicast locator, as rmw's LOCALHOST range does);
       participants find each other through the initial peer 127.0.0.1 (participant ids 0..31). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>rlga_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>rlga_udp_loopback</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="rlga_localhost" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>rlga_shm</transport_id>
          <transport_id>rlga_udp_loopback</transport_id>
        </userTransports>
        <builtin>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
