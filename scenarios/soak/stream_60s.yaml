# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# A minute of the soak (stream_1h.yaml, same stream): broilers of mixed size at uneven
# spacings inside the controller's observable envelope at t_c = 1 s, one in ten walking,
# fed through the plant's eight slots; the test suite runs it in virtual time.
name: soak_stream_60s
description: One minute of a seeded stream of mixed broilers, walkers among them, at t_c = 1 s
seed: 15
duration_s: 60.0
time: virtual
plant:
  surface: c1
  stream:
    spacing_m: {dist: envelope, margin: 0.05}
    length_m: {dist: uniform, low: 0.20, high: 0.30}
    height_m: {dist: uniform, low: 0.16, high: 0.24}
    mass_kg: {dist: normal, mean: 2.2, std: 0.3, low: 1.5, high: 3.0}
    mu_s: {dist: uniform, low: 0.55, high: 0.8}
    mu_k: {dist: uniform, low: 0.45, high: 0.55}
    walkers: 0.1
    # walkers walk on the belt upstream of the sensors only: walking in front of them,
    # the controller reads the bird's move against the belt as LAH1 disagreeing with the
    # LAV (beyond its 10 mm edge band) and stops the line (docs/scenarios.md, "Streams")
    walk_in_sight: false
expect:
  - kind: stream
    presented_min: 55
    lost_max: 0
    presented_per_min_min: 55
    cycle_error_p95_max_s: 0.15
    trigger_error_p95_max_m: 0.005
    false_alarms_per_h_max: 0
    why: >-
      the line's rate: a bird a cycle, every bird accounted for; 15 % of t_c at p95
      (a minute of 20 reached 122 ms with a few cycles lost to spacings at the
      envelope's edges, bench/soak.py) and the paper's 5 mm trigger goal, minute by
      minute; an alarm no walker explains
      is a false one. No bound on missed slips: nothing slips here (law
      (14) and the drives' ramps stay under mu g, the walkers walk out of sight), and a
      bound where nothing slipped would show nothing
  - kind: cycle_time
    target_s: 1.0
    max_error_s: 0.25
    why: a quarter cycle for any one cycle, as Example 3
  - kind: trigger_error
    p95_m: 0.005
    why: the paper's accuracy goal over the whole run
