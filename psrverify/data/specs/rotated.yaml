# The issue's test of action mappings (paper sec. 6, "Future work"): a source that is SET-2's
# target maze turned 90 degrees clockwise, its sensors turned with it (north -> east,
# west -> north: it senses [E, N]), so that only a mapping of the letters makes it the target.
name: rotated
description: >
  SET-2's target maze (specs/set2.yaml) as the target, and as the one source the same maze
  turned 90 degrees clockwise with its sensors turned too (SET-2 senses [N, W]; the source
  senses [E, N]).  Matched by name the source's actions point the wrong way; under the
  rotation it is the target exactly.
facts:
  - "the source is the target turned 90 degrees clockwise: source E is target N, S is E, W is S, N is W; sensors [E, N] read as the target's [N, W]"
pocman:
  sensors: [N, W]
  sensor_accuracy: 0.95
  action_success: 0.9
  step_reward: -1
  pellet_reward: 10
tasks:
  - name: rotated
    role: source
    mapping: auto
    pocman: {sensors: [E, N]}
    facts:
      - "SET-2's target turned 90 degrees clockwise: 8 free cells, PSR dimension 8"
      - psr_dimension: 8
    maze: |
      ..S
      .#.
      .#.
      P##
  - name: target
    role: target
    facts:
      - "SET-2's target (specs/set2.yaml)"
      - psr_dimension: 8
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
  seed: 0
