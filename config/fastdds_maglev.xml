<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS transport profile of the maglev system (maglev run sets
  FASTRTPS_DEFAULT_PROFILES_FILE to the installed copy unless it is set already; on a real
  install export it yourself, see README "On a real ROS 2 Jazzy install").

  The 1 kHz streams keep 1000 samples (1 s) in each publisher's history, so a subscriber
  that is not scheduled for up to a second (the recorder or the monitor on a loaded host)
  still gets every sample. Fast DDS's default shared-memory transport cannot hold that
  much: a 0.5 MB segment per participant and 512 waiting notifications per port lose
  whatever a stalled subscriber has not taken after ~70 ms at the default run's ~7000
  messages/s. These are the same two transports (shared memory, UDPv4), bigger.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>maglev_shm</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
        <port_queue_capacity>16384</port_queue_capacity>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>maglev_udp</transport_id>
        <type>UDPv4</type>
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="maglev_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>maglev_shm</transport_id>
          <transport_id>maglev_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
