# A task read from a Cassandra .POMDP file, by a path relative to this spec.
name: tiger-file
description: The tiger problem read from the shipped tiger.aaai.POMDP file.
tasks:
  - name: tiger
    pomdp_file: ../../pomdp-files/tiger.aaai.POMDP
