# VARIANT of SET-2 (specs/set2.yaml) to test one diagnosis of its transfer result: in
# set2.yaml the four validating tests have probability <= 0.002 in the 4-cell sources (no
# east-west corridors), so Algorithm 3's similarity is driven by sensor noise.  Here the
# target maze, validating tests, probe_state and every parameter are copied unchanged from
# specs/set2.yaml; only the two sources differ: each is the set2 source with its pellet
# corridor lengthened by two cells, so that the first three validating tests are
# noise-free walks in the sources.
name: set2-corridor-sources
description: >
  VARIANT of SET-2 (not the paper's stated sizes): the SET-2 target, validating tests and
  parameters of specs/set2.yaml, with two 6-cell sources whose east-west corridors make
  the validating tests (S2-1)^2(E1-1)^2, (N2-1)(N0-1)(E1-1)(E1-1) and (E1-1)^2 noise-free
  walks.  This deliberately gives up the paper's "the sources have 4 core tests" fact.
facts:
  - "VARIANT, NOT the paper's SET-2: this spec deliberately gives up the paper's fact 'the source task and target task have 4 and 8 core tests' (sec. 5); the sources have 6 free cells and more than 4 core tests"
  - "purpose: test the diagnosis that SET-2's transfer fails because the validating tests have probability <= 0.002 in the 4-cell sources"
  - "target maze, validating tests, probe_state, pocman, planning, genetic and experiment parameters copied unchanged from specs/set2.yaml"
  - "SET-2 senses in north and west directions (sec. 5): every task has sensors [N, W], 4 readings x 2 rewards = 8 observations"
  - "each source (6 cells) is smaller than the target (8 cells)"
pocman:
  sensors: [N, W]
  sensor_accuracy: 0.95
  action_success: 0.9
  step_reward: -1
  pellet_reward: 10
tasks:
  - name: source-1
    role: source
    facts:
      - "6 free cells: set2's source-1 with the bottom corridor two cells longer; PSR dimension 6 (exact), more than the paper's 4"
      - "the float discovery finds rank 5 (cond P(Q|H) = 3.4e13, float predictions still within 5e-12): the float_matches_exact check FAILS for this source, so `check` exits with status 1"
      - "(S2-1)^2(E1-1)^2 is a noise-free walk from the start: probability 0.484 from r1c1, as in the target (0.484); (E1-1)^2 is one from r3c1 (0.733); (N2-1)(N0-1)(E1-1)(E1-1) is not (at most 0.0015)"
      - "start r1c1 is a north-west corner like the target's start: source-1 after (N0-1) stays there and resembles the target start; optimal action South, as in the target"
      - "after (S2-1)(S2-1) the agent is at r3c1 (belief 0.90) with the pellet three cells east: optimal action East (the paper's blue dot)"
    maze: |
      S###
      .###
      ...P
  - name: source-2
    role: source
    facts:
      - "6 free cells: set2's source-2 with the top corridor two cells longer; PSR dimension 6 (exact and float), more than the paper's 4"
      - "(N2-1)(N0-1)(E1-1)(E1-1) is a noise-free walk from the start: probability 0.485 from r3c1, as in the target from r3c1 (0.485); (E1-1)^2 is one from r1c1 (0.735); (S2-1)^2(E1-1)^2 is not (at most 0.0002)"
      - "the history offset (E2-1) at the start bumps into the east wall of r3c1 and stays (noise-free); optimal action there is North, unlike the target start"
      - "after (N2-1)(W2-1)(N0-1) (north, bump west, north into the NW corner) the agent is at r1c1 (belief 0.98) with the pellet three cells east: optimal action East (the paper's blue dot)"
    maze: |
      ...P
      .###
      S###
  - name: target
    role: target
    facts:
      - "the SET-2 target of specs/set2.yaml, unchanged (8 free cells, PSR dimension 8)"
      - "start r1c1: optimal action South; probe_state r3c1 (red dot): optimal action East"
      - "(N2-1)(N0-1)(E2-1)(E2+10) still needs sensor noise or a slip in every task (about 1e-9 at most from any cell)"
    maze: |
      S..#
      .###
      ...P
validating_tests:
  - (S2-1)^2(E1-1)^2
  - (N2-1)(N0-1)(E1-1)(E1-1)
  - (E1-1)^2
  - (N2-1)(N0-1)(E2-1)(E2+10)
probe_state: r3c1
planning:
  tilings: 8            # "8 overlapping hypercube tilings"
  levels: null          # one level per core test: 0.125 for the 8-dimensional target
  offset: null          # step / tilings: 0.015625 for the target
  trajectories: 100     # "100 trajectories each of length 50"
  trajectory_length: 50
  epochs: 1
  episode_steps: 100    # "till 100 time-steps or till the Pocman emerges victorious"
genetic:
  population: 50        # "generations = 30, population = 50 throughout our experiments"
  generations: 30
  max_length: 10        # "the maximum size of every individual ... is limited to 10"
  crossover: 0.8
  mutation: 0.15
  indel: 0.5            # "insert or delete elements from individuals with probability 0.5"
  rejection: 0.9
  fitness: product
experiment:
  trials: 10            # "averaged over 10 trials"
  generations_sweep: [1, 5, 10, 20, 30, 50]   # Fig. 4, population 50
  population_sweep: [5, 10, 20, 30, 50, 80]   # Fig. 5, 30 generations
  seed: 0
# The paper's figures (sec. 5), as in set2.yaml: this variant gives up "4 core tests" on purpose.
paper:
  core_tests: {sources: 4, target: 8}
  core_test_projection: does not work well (sec. 4.3.1)
  validating_test_projection: 1.9
  correlations: {start: [0.902, 0.001], tolerance: 0.1}
  offsets:
    start: ["(N0-1)", "(E2-1)"]
    probe: ["(S2-1)^2", "(N2-1)(W2-1)(N0-1)"]
  actions:
    start: {action: S, source: source-1}
    probe: {action: E, sources: [E, E]}
  similarities: {probe: [0.73, 0.42], tolerance: 0.05}
  return_bounds: {best: 2, worst: -100}
  validating_probabilities: "not given (DESIGN gap 4: the fourth needs sensor noise or a slip)"
