# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Seven broilers of mixed length (0.22-0.30 m) at uneven front-to-front spacings (0.58-0.72
# m), t_c = 0.8 s: each inside the observable envelope for a cycle that starts at the
# controller's arrival cap (0.553..0.730 m, docs/controller.md "Holding the cycle"). The
# 0.72 m spacing right after the 0.58 m one starts from a belt the close bird slowed: it
# was lost (0.90 s) while the next bird was looked for at the LAV alone, and is held
# (0.876 s in virtual time) since LAH1's first beam is the sighting point while LAH1 is
# empty (singulation.lah_sighting).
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
    gap_m: 0.48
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
