<?xml version="1.0" encoding="UTF-8"?>
<!-- Keeps every DDS socket of autocal's nodes on 127.0.0.1: built-in transports
     off, one UDPv4 transport bound to loopback, shared memory, loopback
     metatraffic and initial peers. Set through FASTRTPS_DEFAULT_PROFILES_FILE
     (tools/env.sh does it). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>autocal_udp_loopback</transport_id>
      <type>UDPv4</type>
      <!-- Initial peers are probed for this many participant ids per host (default 4):
           a whole graph with its tests runs more participants than that. -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>autocal_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="autocal_loopback" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>autocal_udp_loopback</transport_id>
        <transport_id>autocal_shm</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </initialPeersList>
        <discovery_config>
          <!-- Announce often at start: a participant that misses the first exchange is
               found within 100 ms, not after the default 3 s announcement period. -->
          <initialAnnouncements>
            <count>20</count>
            <period><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
          <!-- A participant that stops announcing (its process was killed) leaves the graph after
               the lease: the table stops a goal whose sender is gone within 1 s of the kill
               (tests/test_rotary_table_sender.py). Announcements come several times a lease, so a
               loaded machine that delays a few does not remove a live participant. -->
          <leaseDuration><sec>0</sec><nanosec>700000000</nanosec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>150000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
      <participantID>-1</participantID>
    </rtps>
  </participant>
</profiles>
