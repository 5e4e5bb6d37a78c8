# The live twin: an ISO 8608 class C road (seed 0) streamed at real time drives the simulator,
# which publishes ride_state, imu and /clock at 1 kHz, run_metrics after every 20 s stream, and
# /diagnostics once a second. The road loops, so a design set through set_suspension_params is
# scored on the same road by the next stream.
launch:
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
        - {name: wait_for_nodes, value: simulator}  # a stream starts once this twin's simulator listens
  - node:
      pkg: hp_ros
      exec: simulator
      name: simulator
      param:
        - {name: duration_s, value: 20.0}
        - {name: warmup_s, value: 2.0}
        - {name: publish_decimation, value: 1}
