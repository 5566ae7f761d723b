# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# The C2 drive stops its heartbeat (a drive whose CANopen stack hangs). The controller's
# heartbeat consumer must notice within its timeout and go to the safe state.
name: heartbeat_loss
description: Drive heartbeat loss -> safe state
seed: 18
duration_s: 5.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
faults:
  - {kind: drive_heartbeat_stop, node: 2, at_s: 2.0, duration_s: 2.0}
expect:
  - kind: safe_state
    within_s: 0.7
    why: the 0.5 s heartbeat timeout (can.heartbeat_timeout_s), up to 100 ms since the last beat, and a poll
  - kind: real_time
