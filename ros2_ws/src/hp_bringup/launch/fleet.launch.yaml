# A fleet of trucks, each in its own namespace (/truck_01, /truck_02, ...) with its own looping
# ISO 8608 road (class C, seed = truck number) and simulator (ride_state, imu and its own clock
# /truck_NN/clock at 100 Hz; /diagnostics is /truck_NN/diagnostics), and a recorder per truck
# (or one for the fleet). With optimize:=truck_NN, a KOA optimiser tunes that truck's struts on
# its simulator. hp-twin launch starts trucks:=N trucks; ros2 launch starts the one truck that
# truck:= and index:= name (truck_01 by default).
launch:
  - arg: {name: trucks, default: "3", description: "number of trucks, /truck_01 ... (hp-twin launch; ros2 launch starts one: truck:=, index:=)"}
  - arg: {name: truck, default: truck_01, description: "the truck (ros2 launch; hp-twin launch sets it per truck)"}
  - arg: {name: index, default: "1", description: "the truck's number, its road seed (ros2 launch; hp-twin launch sets it per truck)"}
  - arg:
      name: recording
      default: per_truck
      description: "per_truck: a recorder and bag per truck, BAG_DIR/truck_NN/bag; fleet: one bag BAG_DIR/fleet_bag; none"
      choice: [{value: per_truck}, {value: fleet}, {value: none}]
  - arg: {name: bag_dir, default: runs/fleet, description: "where the bags (and optimiser results) go"}
  - arg: {name: optimize, default: "", description: "also start the optimiser for this truck (truck_NN)"}
  # hp-launch: the recorders stop after the trucks (they hold what the trucks sent); the group
  # that pushes the namespace $(var truck) is one truck, repeated for truck_01 .. truck_NN
  - let: {name: hp_launch, value: "{stop_order: {recorder: 1, fleet_recorder: 1}, fleet: {count: trucks, truck: truck, index: index}}"}
  # the recorder a truck's road waits for (hp_ros.start_gate: names relative to the truck)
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
      # each truck's status and clock stay in its namespace: no topic reaches another truck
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
          exec: road
          name: road
          param:
            - {name: source, value: iso8608}
            - {name: road_class, value: C}
            - {name: road_seed, value: $(var index)}
            - {name: duration_s, value: 20.0}
            - {name: rate_factor, value: 1.0}
            - {name: loop, value: true}
            - {name: wait_for_nodes, value: "simulator,$(var recorder_node)"}  # its simulator, and its recorder
      - node:
          pkg: hp_ros
          exec: simulator
          name: simulator
          param:
            - {name: duration_s, value: 20.0}
            - {name: publish_decimation, value: 10}
      - node:
          if: "$(equals $(var optimize) $(var truck))"
          pkg: hp_ros
          exec: optimizer
          name: optimizer
          launch-prefix: nice -n 10
          param:
            - {name: algorithm, value: koa}
            - {name: population_size, value: 20}
            - {name: generations, value: 50}
            - {name: duration_s, value: 20.0}
            - {name: road_class, value: C}
            - {name: road_seed, value: $(var index)}
            - {name: wait_for_simulators_s, value: 60.0}
            - {name: simulator_filter, value: ^/$(var truck)/}  # this truck's simulator only
            - {name: output_dir, value: $(var bag_dir)/$(var truck)/optimizer}
