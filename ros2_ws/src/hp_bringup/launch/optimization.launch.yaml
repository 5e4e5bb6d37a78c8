# The paper's optimisation through ROS: KOA, population 20, 50 generations on one 20 s class C
# road (seed 0), spread over two simulator processes in namespaces /sim_a and /sim_b. The
# optimiser records and re-scores the baseline and every new best design, writes
# optimizer_output/result.json and optimizer_output/best_params.yaml (a --params-file for the
# simulator) and ends the launch when it is done.
launch:
  - arg: {name: output_dir, default: optimizer_output, description: "where the optimiser writes its results"}
  - node:
      pkg: hp_ros
      exec: simulator
      name: simulator
      namespace: sim_a
      param:
        - {name: num_threads, value: 1}
        - {name: publish_clock, value: false}
  - node:
      pkg: hp_ros
      exec: simulator
      name: simulator
      namespace: sim_b
      param:
        - {name: num_threads, value: 1}
        - {name: publish_clock, value: false}
  - node:
      pkg: hp_ros
      exec: optimizer
      name: optimizer
      on_exit: shutdown  # its end (the result written) ends the launch
      param:
        - {name: algorithm, value: koa}
        - {name: population_size, value: 20}
        - {name: generations, value: 50}
        - {name: seed, value: 0}
        - {name: duration_s, value: 20.0}
        - {name: warmup_s, value: 2.0}
        - {name: road_class, value: C}
        - {name: road_seed, value: 0}
        - {name: min_simulators, value: 2}
        - {name: record_best, value: true}
        - {name: output_dir, value: $(var output_dir)}
