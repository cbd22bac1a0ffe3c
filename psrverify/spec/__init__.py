"""YAML specs -> frozen dataclasses, every number exact, every error at ``file:line: key.path``.

The node-by-node reading (exact numbers from their text, ``file:line: key.path``
errors, "did you mean" on unknown keys) is :mod:`psrverify.yamlnodes`; this
package knows what a spec contains: :mod:`~psrverify.spec.values` (:class:`Spec`,
:class:`Task`, :class:`FactSpec`), :mod:`~psrverify.spec.explicit` (explicit POMDPs),
:mod:`~psrverify.spec.reader` (Pocman parameters, files, facts, mazes),
:mod:`~psrverify.spec.tasks` (the ``tasks:`` list) and :mod:`~psrverify.spec.load`
(:func:`load_spec`, :func:`load_model`).

Format::

    name: set2                    # optional, default: the file name without suffix; a plain
                                  # name (letters, digits, - _ .; not starting with '.')
    description: free text        # optional
    facts:                        # optional; each entry a string (a prose note) or a
      - "a note in prose"         # one-key mapping {kind: arguments}, checked by
      - {free_cells: 8}           # psrverify.facts (see FactSpec)
    paper:                        # optional: the paper's figures, read as plain values
      fig4: {mean: 5.2, trials: 10}   # (numbers exact); claims read them, see Spec.where
    pocman:                       # defaults for every maze task, each overridable per task
      sensors: [N, W]             #   directions sensed; first = most significant bit
      sensor_accuracy: 0.95       #   exact numbers: 0.95 or 19/20
      action_success: 0.9         #   slips to each perpendicular direction: (1 - 0.9) / 2
      step_reward: -1             #   integers: they become part of observation names
      pellet_reward: 10
    tasks:                        # at least one
      - name: target              # unique
        role: target              # source | target | null (default); at most one target,
                                  # and sources need a target with the same actions and observations
        facts: [...]              # as at the top level
        pocman: {sensors: [N, W]} # key-by-key override (maze tasks only)
        maze: |                   # exactly one of maze / pomdp / pomdp_file
          S..#                    #   a literal block (or a list of row strings):
          .###                    #   '#' wall, '.' free, 'S' start, 'P' pellet;
          ...P                    #   see psrverify.pocman
      - name: tiger
        pomdp:                    # an explicit POMDP, every number exact
          states: [left, right]
          actions: [listen, open-left, open-right]
          observations: [hear-left, hear-right]
          start: uniform          # or a list [1/2, 1/2] or a mapping {left: 1/2, right: 1/2}
          T:                      # per action name ("*" = every action not listed):
            listen: identity      #   identity | uniform | a list of rows | {state: row}
            "*": uniform          #   a row: a list, a mapping {state: p} (missing = 0), or uniform
          O:                      # O rows are indexed by the *next* state
            listen: [[0.85, 0.15], [0.15, 0.85]]
            "*": uniform
          discount: 0.95          # optional, exact, 0 < discount <= 1
          R:                      # optional reward rules R(action, state, next_state, observation):
            - {action: listen, value: -1}             # an omitted key (or "*") matches every name;
            - {action: open-left, state: left, value: -100}   # a later rule overrides an earlier
      - name: tiger-file                              # one where both match; unmatched = 0
        pomdp_file: ../data/pomdp-files/tiger.aaai.POMDP   # relative to this spec file
        renormalise: false        # passed to psrverify.cassandra.load (default: load_spec's)
    validating_tests:             # in the paper's notation (or a:o pairs), target's names only
      - (S2-1)^2(E1-1)^2
    # or: validating_tests: auto        (chosen exactly, psrverify.transfer.choice)
    # or: validating_tests: {auto: {max_length: 3, count: 4, criterion: separation}, tests: [...]}
    #     (fields of psrverify.params.ChoiceParams; tests: the hand-coded ones, kept for comparison)
    probe_state: r3c1             # the paper's "red dot": a state of the target
    planning:   {tilings: 8, ...}       # fields of psrverify.params.QLearningParams
    genetic:    {population: 50, ...}   # fields of psrverify.params.GeneticParams
    experiment: {trials: 10, ...}       # fields of psrverify.params.ExperimentParams

Every row of an explicit POMDP must sum to exactly 1.  A ``.POMDP`` file can
stand in for a whole spec: :func:`load_model` chooses by suffix.
"""

from psrverify.spec.load import load_model as load_model
from psrverify.spec.load import load_spec as load_spec
from psrverify.spec.values import ROLES as ROLES
from psrverify.spec.values import FactSpec as FactSpec
from psrverify.spec.values import Spec as Spec
from psrverify.spec.values import Task as Task
from psrverify.spec.values import check_spec_name as check_spec_name
from psrverify.spec.values import pick_task as pick_task

__all__ = ["ROLES", "FactSpec", "Spec", "Task", "load_spec", "load_model", "check_spec_name", "pick_task"]
