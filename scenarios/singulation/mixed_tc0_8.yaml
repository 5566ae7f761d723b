# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Seven broilers of mixed length (0.22-0.30 m) at uneven front-to-front spacings (0.58-0.70
# m), t_c = 0.8 s, each inside the observable envelope for the speed its cycle starts at
# (docs/controller.md "Holding the cycle"): 0.553..0.730 m from the controller's arrival
# cap. The 0.62 m spacing right after the 0.58 m one is at the envelope's edge: its cycle
# starts from a belt the close bird slowed (0.25-0.42 m/s at that bird's trigger, by the
# phase of the polls), from where the envelope reaches 0.60-0.68 m with LAH1's first beam
# as the sighting point (singulation.lah_sighting); the cycle took 0.80-0.854 s at every
# phase. That spacing was 0.72 m until December 2026, outside the envelope from those
# speeds: its cycle took 0.86-0.96 s by the phase and passed the 10 % bound at 6 phases of
# 20 (campaigns/poll_phase.yaml; docs/virtual-time.md "One phase per run").
name: mixed_tc0_8
description: Seven broilers of mixed length at uneven spacings inside the observable envelope, t_c = 0.8
  s
seed: 11
duration_s: 10.5
controller:
  singulation:
    cycle_s: 0.8
plant:
  surface: c1
  c1:
    tau_s: 0.25
  c2:
    tau_s: 0.25
  objects:
  - shape: broiler
    height_m: 0.2
    mass_kg: 2.0
    mu_s: 0.6
    mu_k: 0.5
    length_m: 0.25
    x0_m: 0.996
  - shape: broiler
    height_m: 0.2
    mass_kg: 2.0
    mu_s: 0.6
    mu_k: 0.5
    length_m: 0.22
    gap_m: 0.35
  - shape: broiler
    height_m: 0.2
    mass_kg: 2.0
    mu_s: 0.6
    mu_k: 0.5
    length_m: 0.28
    gap_m: 0.48
  - shape: broiler
    height_m: 0.2
    mass_kg: 2.0
    mu_s: 0.6
    mu_k: 0.5
    length_m: 0.24
    gap_m: 0.3
  - shape: broiler
    height_m: 0.2
    mass_kg: 2.0
    mu_s: 0.6
    mu_k: 0.5
    length_m: 0.3
    gap_m: 0.38
  - shape: broiler
    height_m: 0.2
    mass_kg: 2.0
    mu_s: 0.6
    mu_k: 0.5
    length_m: 0.23
    gap_m: 0.35
  - shape: broiler
    height_m: 0.2
    mass_kg: 2.0
    mu_s: 0.6
    mu_k: 0.5
    length_m: 0.27
    gap_m: 0.45
expect:
- kind: all_presented
  count: 7
- kind: cycle_time
  target_s: 0.8
  max_error_s: 0.08
  why: >-
      10 % of t_c, the bench's bound, for every cycle: each spacing lies inside the observable
      envelope
- kind: trigger_error
  p95_m: 0.005
- kind: no_false_slip_alarm
