# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# The C1 drive node goes silent for 1.5 s (its transceiver stops sending: no TPDO, no
# heartbeat, no EMCY reach the bus; it still hears the controller). Its data age past
# the limit first (drive-data-stale), then its heartbeat is missed (heartbeat-loss).
# When it is heard again, an echo shows its data fresh, and the controller recovers.
name: can_silence
description: C1 node silent for 1.5 s -> stale data and heartbeat loss, safe state, recovery
seed: 23
duration_s: 7.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
faults:
  - {kind: can_silence, node: 1, at_s: 2.0, duration_s: 1.5}
expect:
  - kind: safe_state
    within_s: 0.4
    why: >-
      the age limit can.tpdo_timeout_s (0.25 s since the last TPDO, sent up to one
      10 ms event timer before the silence), then the next poll (40 ms) writes the
      lamp; margin for a loaded machine
  - kind: recovery
    within_s: 2.5
    why: >-
      the first TPDO and heartbeat within 100 ms of the end, an echo (a few polls),
      then 25 healthy polls (1 s): about 1.2 s; margin for a loaded machine
