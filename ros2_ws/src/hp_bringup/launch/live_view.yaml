description: >-
  The live twin to watch: the class C road (seed 0) looping at real time, the simulator
  (ride_state, imu and /clock at 1 kHz), the same truck on the same road as a truck's
  telemetry stack would publish it (virtual_truck, 100 Hz, /twin/truck/...) with the strut
  monitor on it (/twin/strut_health: verdicts, estimates, payload, road roughness), the
  recorder (every topic into a bag), the Foxglove WebSocket bridge and the strut-health page. Started by `hp-twin live`, which sets
  the HP_LIVE_* variables (ports, bind address, bag directory) and prints the URLs to open.
nodes:
  - name: recorder
    package: hp_bag
    executable: hp-record
    args: ["-o", "${HP_LIVE_BAG}"]
    stop_order: 1  # stopped after the others: it holds what they sent
  - name: road
    namespace: /twin
    package: hp_ros
    executable: road
    parameters:
      - {source: iso8608, road_class: C, road_seed: 0, speed_m_s: 20.0, duration_s: 20.0, rate_factor: 1.0,
         loop: true, wait_for_nodes: "simulator,/recorder"}  # named: a bridge or page subscribes too
  - name: simulator
    namespace: /twin
    package: hp_ros
    executable: simulator
    parameters:
      - {duration_s: 20.0, warmup_s: 2.0, publish_decimation: 1}
  - name: strut_monitor
    namespace: /twin
    package: hp_ros
    executable: strut_monitor
    nice: 5
    parameters:
      - {speed_m_s: 20.0}
  - name: virtual_truck
    namespace: /twin
    package: hp_ros
    executable: virtual_truck
    nice: 5
    parameters:
      - {rate_hz: 100.0, road_class: C, road_seed: 0, speed_m_s: 20.0, duration_s: 7200.0,
         wait_for_nodes: "strut_monitor,/recorder"}
  - name: foxglove_bridge
    package: hp_live
    executable: foxglove_bridge
    nice: 5
    ros_args: ["-p", "port:=${HP_LIVE_PORT}", "-p", "address:=${HP_LIVE_ADDRESS}"]
  - name: strut_health_page
    namespace: /twin
    package: hp_live
    executable: strut_health_page
    nice: 5
    ros_args: ["-p", "http_port:=${HP_LIVE_PAGE_PORT}", "-p", "ws_port:=${HP_LIVE_PAGE_DATA_PORT}", "-p", "address:=${HP_LIVE_ADDRESS}"]
