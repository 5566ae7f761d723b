# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# The whole CAN bus off for 1 s: no frame reaches anyone (the drives keep the last
# target they got). Every drive's data age past the limit: drive-data-stale, then
# heartbeat-loss. When the bus is back, the conveyors get their 0 and ramp down, an echo
# shows the data fresh, and the controller recovers.
name: bus_off
description: CAN bus off for 1 s -> safe state, recovery with fresh data
seed: 24
duration_s: 7.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
faults:
  - {kind: bus_off, off_s: 1.0, at_s: 2.0}
expect:
  - kind: safe_state
    within_s: 0.4
    why: >-
      the age limit can.tpdo_timeout_s (0.25 s since the last TPDO before the bus
      went off), then the next poll (40 ms) writes the lamp (the lamp is on Modbus,
      not on the bus); margin for a loaded machine
  - kind: recovery
    within_s: 3.5
    why: >-
      C2 stops from 0.46 m/s only once its 0 arrives after the bus is back (ramp
      0.12 s, then its 0.25 s lag to within 20 mm/s: 0.8 s), then an echo (a few
      polls) and 25 healthy polls (1 s): about 2 s; margin for a loaded machine
