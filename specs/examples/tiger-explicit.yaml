# The tiger problem (Kaelbling, Littman & Cassandra 1998) written out in the spec itself.
# The same model as ../../data/pomdp-files/tiger.aaai.POMDP (without its rewards).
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
