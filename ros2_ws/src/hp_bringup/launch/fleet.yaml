description: >-
  A fleet of trucks, each in its own namespace (/truck_01, /truck_02, ...) with its own
  looping ISO 8608 road (class C, seed = truck number) and simulator (ride_state, imu and
  its own clock /truck_NN/clock at 100 Hz; /diagnostics is /truck_NN/diagnostics), and a recorder per truck (or one for
  the fleet). With --optimize truck_NN, a KOA optimiser tunes that truck's struts on its
  simulator. Options: hp-launch fleet --trucks N --recording per_truck|fleet|none
  --bag-dir DIR --optimize truck_NN.
fleet:
  trucks: 3
  recording: per_truck
  truck:
    - name: road
      package: hp_ros
      executable: road
      parameters:
        - {source: iso8608, road_class: C, road_seed: "{index}", duration_s: 20.0, rate_factor: 1.0, loop: true,
           wait_for_nodes: "simulator,{recorder}"}  # its simulator, and its recorder when there is one
    - name: simulator
      package: hp_ros
      executable: simulator
      parameters:
        - {duration_s: 20.0, publish_decimation: 10}
  optimizer:
    name: optimizer
    package: hp_ros
    executable: optimizer
    nice: 10
    parameters:
      - {algorithm: koa, population_size: 20, generations: 50, duration_s: 20.0, road_class: C,
         road_seed: "{index}", wait_for_simulators_s: 60.0}
