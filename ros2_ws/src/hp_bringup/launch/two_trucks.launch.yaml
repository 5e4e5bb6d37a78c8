# Two trucks in two namespaces: /truck1 drives a class C road (seed 1) with the baseline
# struts, /truck2 a class D road (seed 2) with the paper's KOA design (front struts on FL and
# FR, rear on RL and RR). Each has its own road
# and simulator; only /truck1 publishes /clock (one clock per ROS domain).
launch:
  - group:
      - push-ros-namespace: {namespace: truck1}
      - node:
          pkg: hp_ros
          exec: road
          name: road
          param:
            - {name: road_class, value: C}
            - {name: road_seed, value: 1}
            - {name: duration_s, value: 20.0}
            - {name: loop, value: true}
      - node:
          pkg: hp_ros
          exec: simulator
          name: simulator
          param:
            - {name: publish_decimation, value: 10}
  - group:
      - push-ros-namespace: {namespace: truck2}
      - node:
          pkg: hp_ros
          exec: road
          name: road
          param:
            - {name: road_class, value: D}
            - {name: road_seed, value: 2}
            - {name: duration_s, value: 20.0}
            - {name: loop, value: true}
      - node:
          pkg: hp_ros
          exec: simulator
          name: simulator
          param:
            - {name: publish_decimation, value: 10}
            - {name: publish_clock, value: false}
            - name: fl
              param:
                - {name: charge_pressure_pa, value: 7.0e+6}
                - {name: gas_volume_m3, value: 2.85e-3}
                - {name: orifice_diameter_m, value: 3.0e-3}
            - name: fr
              param:
                - {name: charge_pressure_pa, value: 7.0e+6}
                - {name: gas_volume_m3, value: 2.85e-3}
                - {name: orifice_diameter_m, value: 3.0e-3}
            - name: rl
              param:
                - {name: charge_pressure_pa, value: 7.2e+6}
                - {name: gas_volume_m3, value: 2.31e-3}
                - {name: orifice_diameter_m, value: 3.69e-3}
            - name: rr
              param:
                - {name: charge_pressure_pa, value: 7.2e+6}
                - {name: gas_volume_m3, value: 2.31e-3}
                - {name: orifice_diameter_m, value: 3.69e-3}
