# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# LAH1's leading-edge line shorted to the 24 V supply: the 4-20 mA loop carries 24 mA,
# over range (NAMUR NE 43). The 16-bit value saturates at 0x7FFF (20 mA), so the
# controller sees it through the module's own diagnostics (the group diagnostics and
# the gateway status word 0x100C): the sensor fault (do1) and the safe state within two
# polls, and recovery after the wire is mended.
name: short_to_supply
description: LAH1 leading shorted to 24 V -> sensor fault and safe state within two polls, recovery
seed: 22
duration_s: 5.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6}
faults:
  - {kind: short_to_supply, signal: lah1_leading, at_s: 2.0, duration_s: 1.5}
expect:
  - kind: sensor_fault
    within_s: 0.12
    why: >-
      two polls (safety.sensor_fault_polls, 80 ms) after the first poll that can see it;
      the 20 Hz filter needs under 8 ms to carry the value past 20.2 mA, and the fault
      may start just after a poll: 2 x 40 + 8 + up to 29 ms of poll phase = 117 ms
  - kind: safe_state
    within_s: 0.12
    why: the same two polls; the safe state follows the sensor fault in the same poll
  - kind: recovery
    within_s: 2.0
    why: the documented 25 healthy polls (1 s) after the wire is mended, plus the drives' re-enable
  - kind: real_time
