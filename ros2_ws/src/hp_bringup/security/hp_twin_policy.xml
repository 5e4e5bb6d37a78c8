<?xml version="1.0" encoding="UTF-8"?>
<!--
  SROS2 access-control policy for the hp-twin node graph (namespace /twin).
  Untested here: the ROS 2 wheels this project installs are built without Fast DDS security.
  On a full ROS 2 install:
    ros2 security create_keystore keys
    ros2 security create_permission keys /hp_twin/simulator ros2_ws/src/hp_bringup/security/hp_twin_policy.xml
    (and so on for every enclave below), then run each node with
    ROS_SECURITY_KEYSTORE=keys ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce
    and give each node its enclave with the ROS argument  -e /hp_twin/simulator  (and so on)
  Only the enclave /hp_twin/maintenance may change a twin's struts (set_suspension_params,
  the parameter services); every other node may read, run batches and episodes.
-->
<policy version="0.2.0" xmlns:xi="http://www.w3.org/2003/XInclude">
  <enclaves>
    <enclave path="/hp_twin/simulator">
      <profiles>
        <profile ns="/twin" node="simulator">
          <topics publish="ALLOW">
            <topic>ride_state</topic><topic>imu</topic><topic>run_metrics</topic><topic>heartbeat</topic>
            <topic>/clock</topic><topic>/diagnostics</topic><topic>/rosout</topic><topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW"><topic>road</topic><topic>heartbeat</topic></topics>
          <services reply="ALLOW">
            <service>set_suspension_params</service><service>get_suspension_params</service>
            <service>~/set_parameters</service><service>~/set_parameters_atomically</service>
            <service>~/get_parameters</service><service>~/list_parameters</service>
            <service>~/describe_parameters</service><service>~/get_parameter_types</service>
          </services>
        </profile>
        <profile ns="/twin" node="simulator_worker">
          <topics publish="ALLOW"><topic>episode/ride_state</topic><topic>episode/road</topic><topic>/rosout</topic></topics>
          <services reply="ALLOW"><service>evaluate_batch</service></services>
          <actions execute="ALLOW"><action>run_episode</action></actions>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/hp_twin/road">
      <profiles>
        <profile ns="/twin" node="road">
          <topics publish="ALLOW"><topic>road</topic><topic>/diagnostics</topic><topic>/rosout</topic></topics>
          <topics subscribe="ALLOW"><topic>road_in</topic></topics>
          <services reply="ALLOW"><service>~/restart</service><service>~/get_parameters</service></services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/hp_twin/optimizer">
      <profiles>
        <profile ns="/twin" node="optimizer">
          <topics publish="ALLOW"><topic>optimizer_progress</topic><topic>/diagnostics</topic><topic>/rosout</topic></topics>
          <topics subscribe="ALLOW"><topic>heartbeat</topic><topic>episode/ride_state</topic></topics>
          <services request="ALLOW"><service>evaluate_batch</service></services>
          <actions call="ALLOW"><action>run_episode</action></actions>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/hp_twin/strut_monitor">
      <profiles>
        <profile ns="/twin" node="strut_monitor">
          <topics subscribe="ALLOW"><topic>truck/suspension/*</topic><topic>truck/imu</topic></topics>
          <topics publish="ALLOW"><topic>strut_health</topic><topic>/diagnostics</topic><topic>/rosout</topic></topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/hp_twin/virtual_truck">
      <profiles>
        <profile ns="/twin" node="virtual_truck">
          <topics publish="ALLOW">
            <topic>truck/suspension/*</topic><topic>truck/imu</topic><topic>/diagnostics</topic><topic>/rosout</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/hp_twin/recorder">
      <profiles>
        <profile ns="/" node="recorder">
          <topics subscribe="ALLOW"><topic>/*</topic><topic>/twin/*</topic></topics>
          <topics publish="ALLOW"><topic>/diagnostics</topic><topic>/rosout</topic></topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/hp_twin/maintenance">
      <profiles>
        <profile ns="/" node="*">
          <services request="ALLOW">
            <service>/twin/set_suspension_params</service><service>/twin/get_suspension_params</service>
            <service>/twin/simulator/set_parameters</service><service>/twin/simulator/get_parameters</service>
          </services>
          <topics subscribe="ALLOW"><topic>/diagnostics</topic></topics>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
