<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS settings of every hp-twin process (ros2_ws/env.sh sets FASTDDS_DEFAULT_PROFILES_FILE
  to this file unless it is set already). The ROS QoS of each entity still comes from the node;
  this only sets what ROS QoS does not cover.

  heartbeat_period: how often a reliable writer asks its readers what they have (Fast DDS's
  default is 3 s). A node's final report waits until its subscribers acknowledged everything
  it sent, and a lost sample is resent after a heartbeat: at 3 s every stop of a node waited
  up to 3 s; at 0.1 s it waits a tenth of a second, for a few small messages a second per writer.

  resourceLimitsQos: how many samples a writer or reader may hold. Fast DDS's default of 5000
  caps a KEEP_LAST history below its depth: a reliable reader in the same process more than
  about 5000 samples behind a burst (an episode's telemetry) silently lost the rest for good.
  These limits are at least hp_ros.qos.STREAM_DEPTH (65536), so a stream's depth holds; the
  memory is allocated as samples wait, not up front.

  leaseAnnouncement: how often a participant announces itself (Fast DDS's default is 3 s).
  Measured here (two processes, one starting a service, the other waiting for it): in about a
  third of the starts the first announcements did not lead to a match and the service was
  found only at a periodic announcement, 1.6-2.9 s later. At 0.5 s a start is found within
  half a second; the cost is one small datagram per participant and peer twice a second.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="hp_twin_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="hp_twin_writer" is_default_profile="true">
    <times>
      <heartbeat_period><sec>0</sec><nanosec>100000000</nanosec></heartbeat_period>
    </times>
    <topic>
      <resourceLimitsQos>
        <max_samples>65536</max_samples>
        <max_instances>1</max_instances>
        <max_samples_per_instance>65536</max_samples_per_instance>
        <allocated_samples>100</allocated_samples>
      </resourceLimitsQos>
    </topic>
  </data_writer>
  <data_reader profile_name="hp_twin_reader" is_default_profile="true">
    <topic>
      <resourceLimitsQos>
        <max_samples>65536</max_samples>
        <max_instances>1</max_instances>
        <max_samples_per_instance>65536</max_samples_per_instance>
        <allocated_samples>100</allocated_samples>
      </resourceLimitsQos>
    </topic>
  </data_reader>
</profiles>
