description: >-
  A shadow fleet: one twin per truck in operation, each in its own namespace (/truck_01, ...)
  with its telemetry (here a virtual truck at 100 Hz on its own class C road, seed = truck
  number, in the telemetry convention; a real truck's stack publishes the same topics in its
  namespace instead), its strut monitor (strut_health, per-strut /truck_NN/diagnostics, the
  road's roughness at the truck's speed) and a recorder per truck (or one for the fleet).
  Options: hp-launch shadow_fleet --trucks N --recording per_truck|fleet|none --bag-dir DIR.
fleet:
  trucks: 3
  recording: per_truck
  truck:
    - name: strut_monitor
      package: hp_ros
      executable: strut_monitor
      parameters:
        - {speed_m_s: 20.0}
    - name: virtual_truck
      package: hp_ros
      executable: virtual_truck
      parameters:
        - {rate_hz: 100.0, road_class: C, road_seed: "{index}", noise_seed: "{index}", speed_m_s: 20.0,
           duration_s: 3600.0, wait_for_nodes: "strut_monitor,{recorder}"}  # its monitor, and its recorder when there is one
