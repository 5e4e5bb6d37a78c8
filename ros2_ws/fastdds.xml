<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS settings of every hp-twin process (ros2_ws/env.sh sets FASTDDS_DEFAULT_PROFILES_FILE
  to this file unless it is set already). The ROS QoS of each entity still comes from the node;
  this only sets what ROS QoS does not cover.

  heartbeat_period: how often a reliable writer asks its readers what they have (Fast DDS's
  default is 3 s). A node's final report waits until its subscribers acknowledged everything
  it sent, and a lost sample is resent after a heartbeat: at 3 s every stop of a node waited
  up to 3 s; at 0.1 s it waits a tenth of a second, for a few small messages a second per writer.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="hp_twin_writer" is_default_profile="true">
    <times>
      <heartbeat_period><sec>0</sec><nanosec>100000000</nanosec></heartbeat_period>
    </times>
  </data_writer>
</profiles>
