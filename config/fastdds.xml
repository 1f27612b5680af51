<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The Fast DDS profile of the maglev nodes: `maglev run` and the launch file set
  FASTRTPS_DEFAULT_PROFILES_FILE to this file unless you name your own profile (that variable
  or FASTDDS_DEFAULT_PROFILES_FILE); for `ros2 run`, export it yourself. The ROS QoS of every
  topic (reliability, durability, history, depth: maglev_interfaces.contract) still comes from
  the nodes; this file sets only what ROS has no QoS for.

  The 1 kHz loop writes 19 messages a step for a three-car train, each to a reliable reader
  (the recorder). With Fast DDS's default nack suppression (0 s) every write re-arms a timer
  that fires at once on the participant's event thread: ~4 us of that thread per write and
  ~2-4 us more in the writer (scripts/bench_dds_write.py: a write to a reliable reader of
  another process ~20 us of the process's CPU with the default, ~14 us with this profile). A
  suppression of 20 ms lets the timer run: a NACK for a sample sent less than 20 ms ago is
  ignored (that sample is still on its way), and a sample that was lost is sent again on the
  reader's next NACK, which the heartbeat asks for every 50 ms (the default is 3 s).

  Nor does a write carry a heartbeat (disable_heartbeat_piggyback). A writer's history
  (KEEP_LAST 100, the contract's depth) is full most of the time at 1 kHz, and a full history
  makes Fast DDS add a heartbeat to every sample: the reader answers each, and the writer's event
  thread took ~4 us a write for it (scripts/bench_dds_write.py: ~15.8 us of the writing process
  a write with it, ~8-9 us without; the three-car ramp's whole run ~0.95x the CPU, its RTF
  ~1.035x over 8 interleaved pairs). The periodic heartbeat every 50 ms keeps what the
  piggyback was for: a lost sample is asked for again within 50 ms, while the history holds
  the last 100 ms of it at 1 kHz.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <data_writer profile_name="maglev_writer" is_default_profile="true">
      <qos>
        <disable_heartbeat_piggyback>true</disable_heartbeat_piggyback>
      </qos>
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
        <nackSupressionDuration><sec>0</sec><nanosec>20000000</nanosec></nackSupressionDuration>
      </times>
    </data_writer>
  </profiles>
</dds>
