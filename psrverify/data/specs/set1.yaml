# SET-1 of the paper (sec. 5, Fig. 1): the paper gives only the target's size and sensors,
# so the mazes, the two sources and the validating tests are this toolkit's design.
name: set1
description: >
  SET-1 of "Transfer from Multiple Linear PSRs" (sec. 5): a 6-cell target sensing west
  and east, with two 4-cell sources (our choice: the paper gives no sources or
  validating tests for SET-1).  Source-1 is the target's first corridor, source-2 its
  second; the validating tests are ours, written the way the paper writes SET-2's.
facts:
  - "SET-1 senses in west and east directions (sec. 5): every task has sensors [W, E], 4 readings x 2 rewards = 8 observations"
  - "all tasks share the actions N, E, S, W and the 8 observations (sec. 3.2)"
  - "the sources (our design) have PSR dimension 4, the target 6"
  - sensors: [W, E]
  - "validating tests are ours (the paper lists none for SET-1); with sensors W, E reading 2 = binary 10 = no wall west, a wall east"
pocman:
  sensors: [W, E]
  sensor_accuracy: 0.95
  action_success: 0.9
  step_reward: -1
  pellet_reward: 10
tasks:
  - name: source-1
    role: source
    facts:
      - "4 free cells, PSR dimension 4 (exact closure in the design)"
      - "the target's top corridor with the pellet where the target turns south: optimal actions E, E, S"
    maze: |
      S..
      ##P
  - name: source-2
    role: source
    facts:
      - "4 free cells, PSR dimension 4 (exact closure in the design)"
      - "the target's second leg: south down a corridor, then west to the pellet: optimal actions S, S, W"
    maze: |
      #S
      #.
      P.
  - name: target
    role: target
    facts:
      - "6 free cells, senses W and E (sec. 5); PSR dimension 6 (exact closure in the design)"
      - "start r1c1: optimal action East; shortest path to the pellet 5 moves (E, E, S, S, W)"
      - "probe_state r2c3 (cell 4): optimal action South, the first step of source-2's task"
      - free_cells: 6
    maze: |
      S..
      ##.
      #P.
validating_tests:
  - (E3-1)(E2-1)      # east along the top corridor into the east wall
  - (S0-1)(S2-1)      # south through the walled passage, into the bottom corridor
  - (S2-1)(W1+10)     # south then west onto the pellet
  - (E2-1)^2          # bump against an east wall
probe_state: r2c3
planning:
  tilings: 8
  levels: null
  offset: null
  trajectories: 100
  trajectory_length: 50
  epochs: 1
  episode_steps: 100
genetic:
  population: 50
  generations: 30
  max_length: 10
  crossover: 0.8
  mutation: 0.15
  indel: 0.5
  rejection: 0.9
  fitness: product
experiment:
  trials: 10
  generations_sweep: [1, 5, 10, 20, 30, 50]
  population_sweep: [5, 10, 20, 30, 50, 80]
  seed: 0
# The paper's figures (sec. 5), read by the claims table (psrverify/experiments/claims.py).
paper:
  target_states: 6
  core_test_projection: does not work well (sec. 4.3.1)
  validating_test_projection: 1.9
  return_bounds: {best: 2, worst: -100}
  validating_probabilities: not given
