# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Every Modbus request answered with exception 04 (server device failure) for 1.5 s:
# no input image and no output write is taken. The controller counts the polls without
# an image and reaches the safe state after gateway.loss_polls_to_safe_state (5); the
# conveyors go to 0 on the bus (the lamp cannot be written). Once the station answers
# again it recovers by itself.
name: modbus_exception
description: Every request answered with an exception -> safe state, recovery
seed: 24
duration_s: 7.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
faults:
  - {kind: modbus_exception, code: 4, at_s: 2.0, duration_s: 1.5}
expect:
  - kind: safe_state
    within_s: 0.35
    why: >-
      6 polls without an image (more than loss_polls_to_safe_state 5), 40 ms apart, from
      up to a poll of phase: 240-280 ms; each failed read reconnects at once (an
      exception is a late answer, not a lost link); 70 ms for a loaded machine
  - kind: recovery
    within_s: 2.0
    why: >-
      the first poll after the fault reads again (the reconnect is at once), then 25
      healthy polls (1 s); 0.9 s for a loaded machine
