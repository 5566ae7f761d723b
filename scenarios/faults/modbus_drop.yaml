# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Example 3's line while the gateway loses one reply in ten (modbus_drop 0.1, seeded) from
# 2 s to 9 s. A lost reply is a request timeout (gateway.request_timeout_s, 30 ms): that
# poll has no image, the next one reads again; fewer than loss_polls_to_safe_state (5)
# in a row is no reason for the safe state. The controller owes the line: every broiler
# presented, the triggers and cycles within bounds, no false alarm.
name: modbus_drop
description: Example 3 with 10 % of the gateway replies lost -> the line kept, triggers and cycles within bounds
seed: 31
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
  - {kind: modbus_drop, fraction: 0.1, at_s: 2.0, duration_s: 7.0}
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
