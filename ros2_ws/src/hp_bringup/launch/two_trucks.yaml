description: >-
  Two trucks in two namespaces: /truck1 drives a class C road (seed 1) with the baseline
  struts, /truck2 a class D road (seed 2) with the paper's KOA design. Each has its own
  road and simulator; only /truck1 publishes /clock (one clock per ROS domain).
nodes:
  - name: road
    namespace: /truck1
    package: hp_ros
    executable: road
    parameters:
      - {road_class: C, road_seed: 1, duration_s: 20.0, loop: true}
  - name: simulator
    namespace: /truck1
    package: hp_ros
    executable: simulator
    parameters:
      - {publish_decimation: 10}
  - name: road
    namespace: /truck2
    package: hp_ros
    executable: road
    parameters:
      - {road_class: D, road_seed: 2, duration_s: 20.0, loop: true}
  - name: simulator
    namespace: /truck2
    package: hp_ros
    executable: simulator
    parameters:
      - publish_decimation: 10
        publish_clock: false
        front:
          charge_pressure_pa: 7.0e6
          gas_volume_m3: 2.85e-3
          orifice_diameter_m: 3.0e-3
        rear:
          charge_pressure_pa: 7.2e6
          gas_volume_m3: 2.31e-3
          orifice_diameter_m: 3.69e-3
