# Progress of an optimisation run, published once per generation.
# Fitness is minimised: lower is better.

# stamp: time the generation finished. frame_id: unused ("").
std_msgs/Header header

# Algorithm: "koa", "ga", "pso" or "gwo".
string algorithm

# The algorithm's settings as text pairs (for example population_size, seed, variant).
diagnostic_msgs/KeyValue[] settings

# Generation just finished; 0 = the initial population.
uint32 generation

# Objective evaluations used so far, including the initial population, <= budget.
uint32 evaluations

# Total evaluation budget of the run (initial population included).
uint32 budget

# Number of candidates per generation, >= 1.
uint32 population_size

# Best fitness found so far (dimensionless) and the design that reached it.
float64 best_fitness
SuspensionParams best_params

# true when the best design so far satisfies every constraint.
bool best_feasible

# Fitness statistics of this generation's population (dimensionless).
float64 population_fitness_min
float64 population_fitness_mean
float64 population_fitness_max
float64 population_fitness_std

# Number of feasible designs in this generation's population.
uint32 population_feasible_count
