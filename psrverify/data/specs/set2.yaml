# SET-2 of the paper (sec. 5, Fig. 2): the paper's maze figures are missing, so these
# mazes were designed to satisfy every fact the text states.  The numbers of the
# design (ranks, optimal actions, test probabilities) are in each task's facts.
name: set2
description: >
  SET-2 of "Transfer from Multiple Linear PSRs" (sec. 5): two 4-cell sources and an
  8-cell target, all sensing north and west, with the paper's four validating tests.
  Designed mazes (the paper's figures are missing); the reset from the pellet to the
  start belief is this toolkit's choice (a PSR needs a process that goes on).
facts:
  - "SET-2 senses in north and west directions (sec. 5): every task has sensors [N, W], 4 readings x 2 rewards = 8 observations"
  - "all tasks share the actions N, E, S, W and the 8 observations (sec. 3.2)"
  - "the sources have 4 core tests and the target 8 (sec. 5): linear PSR dimensions 4, 4 and 8"
  - sensors: [N, W]
  - "validating tests (S2-1)^2(E1-1)^2, (N2-1)(N0-1)(E1-1)(E1-1), (E1-1)^2, (N2-1)(N0-1)(E2-1)(E2+10) (sec. 5)"
  - "the first three validating tests are noise-free walks of the target; the fourth needs sensor noise or a slip (DESIGN.md gap 4) and has probability 0 from the target's start"
  - "NOT reproduced: 'the maximum possible return is +2' (a 9-move shortest path) cannot hold with 8 free cells; here the shortest path is 5 moves, best return -4 + 10 = +6"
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
      - "4 free cells, PSR dimension 4 (exact closure in the design: belief span 4, test span 4)"
      - "start r1c1 is a north-west corner like the target's start, so the history offset (N0-1) (bump north, see walls N and W) leaves it there: source-1 after (N0-1) resembles the target start; optimal action South, as in the target"
      - "after (S2-1)(S2-1) the agent is at r3c1 (belief 0.90) with the pellet to the east: optimal action East (the paper's blue dot)"
      - psr_dimension: 4
      - offset_leads_to: {history: "(N0-1)", resembles: target_start, then_optimal: S}
      - offset_leads_to: {history: "(S2-1)(S2-1)", then_optimal: E}
    maze: |
      S#
      .#
      .P
  - name: source-2
    role: source
    facts:
      - "4 free cells, PSR dimension 4 (exact closure in the design: belief span 4, test span 4)"
      - "the history offset (E2-1) at the target start bumps into the east wall of r3c1 and stays (noise-free); optimal action there is North, unlike the target start"
      - "after (N2-1)(W2-1)(N0-1) (north, bump west, north into the NW corner) the agent is at r1c1 (belief 0.98) with the pellet to the east: optimal action East (the paper's blue dot)"
      - psr_dimension: 4
      - offset_leads_to: {history: "(E2-1)"}
      - offset_leads_to: {history: "(N2-1)(W2-1)(N0-1)", then_optimal: E}
    maze: |
      .P
      .#
      S#
  - name: target
    role: target
    facts:
      - "8 free cells, senses N and W (sec. 5); PSR dimension 8 (exact closure in the design: belief span 8, test span 8)"
      - "start r1c1 (cell 1): optimal action South (sec. 5): the top corridor r1c2-r1c3 is a dead end"
      - "probe_state r3c1 (cell 5, the paper's red dot): optimal action East"
      - "(S2-1)^2(E1-1)^2: from the start, down the west wall (r2c1, r3c1) then east along the north-walled bottom corridor (r3c2, r3c3); probability 0.484 from the start"
      - "(N2-1)(N0-1)(E1-1)(E1-1): from r3c1, north (r2c1), north into the NW corner r1c1, east along the top corridor (r1c2, r1c3); probability 0.029 from the start, 0.49 from r3c1"
      - "(E1-1)^2: east along a north-walled corridor (top or bottom); probability 0.735 from the start"
      - "(N2-1)(N0-1)(E2-1)(E2+10): only sensor noise can report a west wall right after moving east; probability 0 from the start, about 1e-9 from the bottom corridor"
      - "shortest path start -> pellet: 5 moves (best return +6, not the paper's +2)"
      - free_cells: 8
      - psr_dimension: 8
      - optimal_action: {at: start, action: S}
      - optimal_action: {at: probe, action: E}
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
# The paper's figures (sec. 5), read by the claims table (psrverify/experiments/claims.py).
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
