description: >-
  The paper's optimisation through ROS: KOA, population 20, 50 generations on one 20 s
  class C road (seed 0), spread over two simulator processes in namespaces /sim_a and
  /sim_b. The optimiser records and re-scores the baseline and every new best design,
  writes optimizer_output/result.json and optimizer_output/best_params.yaml (a
  --params-file for the simulator) and ends the launch when it is done.
nodes:
  - name: simulator
    namespace: /sim_a
    package: hp_ros
    executable: simulator
    parameters:
      - num_threads: 1
        publish_clock: false
  - name: simulator
    namespace: /sim_b
    package: hp_ros
    executable: simulator
    parameters:
      - num_threads: 1
        publish_clock: false
  - name: optimizer
    package: hp_ros
    executable: optimizer
    exit_stops_all: true
    parameters:
      - algorithm: koa
        population_size: 20
        generations: 50
        seed: 0
        duration_s: 20.0
        warmup_s: 2.0
        road_class: C
        road_seed: 0
        min_simulators: 2
        record_best: true
        output_dir: optimizer_output
