# A tiny transfer set for fast integration tests: seconds, not minutes.
name: tiny-maze
description: >
  A 3-cell corridor target and two 2-cell sources sensing west and east, with small
  planning and genetic parameters so that `check` and `reproduce` finish quickly.
facts:
  - "not from the paper: a smoke test of the whole pipeline"
pocman:
  sensors: [W, E]
tasks:
  - name: source-east
    role: source
    maze: |
      SP
  - name: source-west
    role: source
    maze: |
      PS
  - name: target
    role: target
    maze: |
      S.P
validating_tests:
  - (E2+10)
  - (E3-1)
  - (W1-1)
probe_state: r1c2
planning:
  trajectories: 10
  trajectory_length: 10
  episodes: 10
  episode_steps: 20
genetic:
  population: 6
  generations: 3
  max_length: 3
experiment:
  trials: 1
  episodes: 5
  generations_sweep: [1, 2]
  population_sweep: [4, 6]
  exhaustive_length: 2
  check_length: 2
  seed: 0
