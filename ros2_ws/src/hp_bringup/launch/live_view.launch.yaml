# The live twin to watch: the class C road (seed 0) looping at real time, the simulator
# (ride_state, imu and /clock at 1 kHz), the same truck on the same road as a truck's telemetry
# stack would publish it (virtual_truck, 100 Hz, /twin/truck/...) with the strut monitor on it
# (/twin/strut_health: verdicts, estimates, payload, road roughness), the recorder (every topic
# into a bag), the Foxglove WebSocket bridge and the strut-health page. `hp-twin live` runs it
# with the ports, bind address and bag directory of its options and prints the URLs to open.
launch:
  - arg: {name: bag, description: "the bag directory to record into (must not exist)"}
  - arg: {name: port, default: "8765", description: "TCP port of the Foxglove WebSocket bridge (0: any free port)"}
  - arg: {name: page_port, default: "8080", description: "TCP port of the strut-health page (0: any free port)"}
  - arg: {name: page_data_port, default: "8081", description: "TCP port of the page's data (0: any free port)"}
  - arg: {name: address, default: 127.0.0.1, description: "address the servers bind to (0.0.0.0: the network)"}
  # hp-launch: the recorder stops after the others, so that it holds what they sent
  - let: {name: hp_launch, value: "{stop_order: {recorder: 1}}"}
  - node:
      pkg: hp_bag
      exec: hp-record
      name: recorder
      args: -o $(var bag)
  - group:
      - push-ros-namespace: {namespace: twin}
      - node:
          pkg: hp_ros
          exec: road
          name: road
          param:
            - {name: source, value: iso8608}
            - {name: road_class, value: C}
            - {name: road_seed, value: 0}
            - {name: speed_m_s, value: 20.0}
            - {name: duration_s, value: 20.0}
            - {name: rate_factor, value: 1.0}
            - {name: loop, value: true}
            - {name: wait_for_nodes, value: "simulator,/recorder"}  # named: a bridge or page subscribes too
      - node:
          pkg: hp_ros
          exec: simulator
          name: simulator
          param:
            - {name: duration_s, value: 20.0}
            - {name: warmup_s, value: 2.0}
            - {name: publish_decimation, value: 1}
      - node:
          pkg: hp_ros
          exec: strut_monitor
          name: strut_monitor
          launch-prefix: nice -n 5
          param:
            - {name: speed_m_s, value: 20.0}
      - node:
          pkg: hp_ros
          exec: virtual_truck
          name: virtual_truck
          launch-prefix: nice -n 5
          param:
            - {name: rate_hz, value: 100.0}
            - {name: road_class, value: C}
            - {name: road_seed, value: 0}
            - {name: speed_m_s, value: 20.0}
            - {name: duration_s, value: 7200.0}
            - {name: wait_for_nodes, value: "strut_monitor,/recorder"}
      - node:
          pkg: hp_live
          exec: strut_health_page
          name: strut_health_page
          launch-prefix: nice -n 5
          param:
            - {name: http_port, value: $(var page_port)}
            - {name: ws_port, value: $(var page_data_port)}
            - {name: address, value: $(var address)}
  - node:
      pkg: hp_live
      exec: foxglove_bridge
      name: foxglove_bridge
      launch-prefix: nice -n 5
      param:
        - {name: port, value: $(var port)}
        - {name: address, value: $(var address)}
