# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Example 3 of Lee & Foong (Fig. 12/13): five broilers at the paper's spacings, one
# presented per cycle t_c = 1 s, C1 held within 0.05..2 m/s (the controller's
# singulation.v_min_m_s / v_max_m_s in plant.yaml).
name: example3_singulation
description: Five broilers singulated at t_c = 1 s; trigger accuracy and cycle times
seed: 3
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
expect:
  - kind: all_presented
    count: 5
  - kind: trigger_error
    p95_m: 0.005
    why: the paper's accuracy goal; the act-at-next-poll baseline would reach v t_s = 18 mm
  - kind: cycle_time
    target_s: 1.0
    max_error_s: 0.25
    why: >-
      a quarter cycle: the drum needs a finger move after each trigger and C1 follows
      (14) through its 0.25 s lag, so a presentation may land a few polls off t_c
  - kind: no_false_slip_alarm
  - kind: real_time
    max_plant_lag_s: 0.005
    max_poll_period_error_s: 0.020
    why: 20 ms is half a poll; beyond that the controller's velocity estimates degrade
