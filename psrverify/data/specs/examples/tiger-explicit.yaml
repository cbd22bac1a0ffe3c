# The tiger problem (Kaelbling, Littman & Cassandra 1998) written out in the spec itself:
# the same model as ../../data/pomdp-files/tiger.aaai.POMDP, rewards and discount included.
name: tiger-explicit
description: The tiger problem as an explicit POMDP; every number is exact.
tasks:
  - name: tiger
    pomdp:
      states: [tiger-left, tiger-right]
      actions: [listen, open-left, open-right]
      observations: [tiger-left, tiger-right]
      start: uniform
      T:
        listen: identity
        "*": uniform            # opening a door resets the problem
      O:
        listen:                 # rows are the next state
          tiger-left: [0.85, 0.15]
          tiger-right: {tiger-left: 3/20, tiger-right: 17/20}
        "*": uniform
      discount: 0.75            # as in tiger.aaai.POMDP (0.95 is also common in the literature)
      R:                        # R(action, state, next_state, observation); omitted = every one
        - {action: listen, value: -1}
        - {action: open-left, state: tiger-left, value: -100}    # the tiger's door
        - {action: open-left, state: tiger-right, value: 10}
        - {action: open-right, state: tiger-left, value: 10}
        - {action: open-right, state: tiger-right, value: -100}
