# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Example 3's line with every gateway connection reset (TCP RST) once at 2.9 s, while the
# third broiler rides LAH1. The controller loses that poll, reconnects (the back-off's
# first step, gateway.reconnect_initial_s 0.1 s) and reads again: fewer than
# loss_polls_to_safe_state (5) polls without an image. It owes the line: every broiler
# presented, the triggers and cycles within bounds, no false alarm.
name: modbus_reset
description: Example 3 with every gateway connection reset once -> the line kept, triggers and cycles within bounds
seed: 32
duration_s: 11.0
plant:
  surface: c1
  c1: {tau_s: 0.25}
  c2: {tau_s: 0.25}
  objects:
    # The paper lists five spacings for five objects: we read each as the gap to the
    # object ahead, the first one's to the object presented just before the run, whose
    # front was at E_D (plant x 1.5 m): so B1's front starts 0.254 m + 0.25 m upstream.
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, x0_m: 0.996}
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, gap_m: 0.152}
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, gap_m: 0.305}
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, gap_m: 0.457}
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, gap_m: 0.203}
faults:
  - {kind: modbus_reset, at_s: 2.9}
expect:
  - kind: all_presented
    count: 5
  - kind: trigger_error
    p95_m: 0.005
    why: the paper's accuracy goal, as in Example 3 without the fault
  - kind: cycle_time
    target_s: 1.0
    max_error_s: 0.25
    why: >-
      a quarter cycle, as in Example 3 (in real time, runs of this line with the fault
      came out 0.20-0.34 s off now and then, not yet understood; virtual time judges it)
  - kind: no_false_slip_alarm
    why: a lost reply or a reset connection is no motion of a bird against its belt
