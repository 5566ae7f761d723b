# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# The C1 drive trips on overcurrent: EMCY 0x2310, FAULT state until reset. The
# controller must see it (EMCY or statusword) and reach the safe state at once.
name: drive_trip
description: C1 drive trip with EMCY -> safe state
seed: 17
duration_s: 5.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
faults:
  - {kind: drive_trip, node: 1, cause: overcurrent, at_s: 2.0}
expect:
  - kind: safe_state
    within_s: 0.1
    why: the EMCY arrives within a drive tick (2 ms); the controller acts on its next poll (40 ms) and writes the lamp in that poll
  - kind: real_time
