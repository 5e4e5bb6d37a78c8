# A shadow fleet: one twin per truck in operation, each in its own namespace (/truck_01, ...)
# with its telemetry (here a virtual truck at 100 Hz on its own class C road, seed = truck
# number, in the telemetry convention; a real truck's stack publishes the same topics in its
# namespace instead), its strut monitor (strut_health, per-strut /truck_NN/diagnostics, the
# road's roughness at the truck's speed) and a recorder per truck (or one for the fleet).
# hp-twin launch starts trucks:=N trucks; ros2 launch the one that truck:= and index:= name.
launch:
  - arg: {name: trucks, default: "3", description: "number of trucks, /truck_01 ... (hp-twin launch; ros2 launch starts one: truck:=, index:=)"}
  - arg: {name: truck, default: truck_01, description: "the truck (ros2 launch; hp-twin launch sets it per truck)"}
  - arg: {name: index, default: "1", description: "the truck's number, its road and noise seed (ros2 launch; hp-twin launch sets it per truck)"}
  - arg:
      name: recording
      default: per_truck
      description: "per_truck: a recorder and bag per truck, BAG_DIR/truck_NN/bag; fleet: one bag BAG_DIR/fleet_bag; none"
      choice: [{value: per_truck}, {value: fleet}, {value: none}]
  - arg: {name: bag_dir, default: runs/shadow-fleet, description: "where the bags go"}
  - let: {name: hp_launch, value: "{stop_order: {recorder: 1, fleet_recorder: 1}, fleet: {count: trucks, truck: truck, index: index}}"}
  - let: {name: recorder_node, value: recorder, if: "$(equals $(var recording) per_truck)"}
  - let: {name: recorder_node, value: /fleet_recorder, if: "$(equals $(var recording) fleet)"}
  - let: {name: recorder_node, value: "", if: "$(equals $(var recording) none)"}
  - node:
      if: "$(equals $(var recording) fleet)"
      pkg: hp_bag
      exec: hp-record
      name: fleet_recorder
      args: "-o $(var bag_dir)/fleet_bag -a -e ^/truck_[0-9][0-9]/"
  - group:
      - push-ros-namespace: {namespace: $(var truck)}
      - set_remap: {from: /diagnostics, to: /$(var truck)/diagnostics}
      - set_remap: {from: /clock, to: /$(var truck)/clock}
      - node:
          if: "$(equals $(var recording) per_truck)"
          pkg: hp_bag
          exec: hp-record
          name: recorder
          args: "-o $(var bag_dir)/$(var truck)/bag -a -e ^/$(var truck)/"
      - node:
          pkg: hp_ros
          exec: strut_monitor
          name: strut_monitor
          param:
            - {name: speed_m_s, value: 20.0}
      - node:
          pkg: hp_ros
          exec: virtual_truck
          name: virtual_truck
          param:
            - {name: rate_hz, value: 100.0}
            - {name: road_class, value: C}
            - {name: road_seed, value: $(var index)}
            - {name: noise_seed, value: $(var index)}
            - {name: speed_m_s, value: 20.0}
            - {name: duration_s, value: 3600.0}
            - {name: wait_for_nodes, value: "strut_monitor,$(var recorder_node)"}  # its monitor, and its recorder
