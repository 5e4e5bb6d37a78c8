description: >-
  The live twin: an ISO 8608 class C road (seed 0) streamed at real time drives the
  simulator, which publishes ride_state, imu and /clock at 1 kHz, run_metrics after every
  20 s stream, and /diagnostics once a second. The road loops, so a design set through
  /set_suspension_params is scored on the same road by the next stream.
nodes:
  - name: road
    package: hp_ros
    executable: road
    parameters:
      - source: iso8608
        road_class: C
        road_seed: 0
        speed_m_s: 20.0
        duration_s: 20.0
        rate_factor: 1.0
        loop: true
        wait_for_nodes: simulator  # a stream starts once this twin's simulator listens
  - name: simulator
    package: hp_ros
    executable: simulator
    parameters:
      - duration_s: 20.0
        warmup_s: 2.0
        publish_decimation: 1
