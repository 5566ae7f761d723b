# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Table IV of Lee & Foong: the accuracy of what the controller reads. A rigid object on
# C1, whose drive is stepped from rest to 0.4 m/s (the C1 drive runs the step in local
# mode, as Example 1's programme: drive_local_speed), through the belt's first-order lag
# (tau 0.25 s). The paper compared 50 LAH readings with the known displacement and a
# tachometer; here the 50 input images the gateway answered from the step on are
# decoded as the controller decodes them and compared with the plant truth (the box's
# front, its speed, their derivative): mean, std, max and min of the absolute errors.
name: table4_accuracy
description: LAH1 position, velocity and acceleration against truth over 50 polls (Table IV)
seed: 4
duration_s: 2.2
plant:
  surface: c1
  c1: {tau_s: 0.25, initial_speed_m_s: 0.0}
  objects:
    # rigid on the belt (mu_s g = 9.8 m/s2 against the step's 1.6 m/s2): it never slips.
    # Its front starts 0.2 m inside LAH1's 0.6 m (120 beams of 5 mm) and travels 0.7 m in
    # 2 s; LAH1 is 1 m long here so that its leading edge stays in view all along
    - {shape: box, length_m: 0.15, height_m: 0.1, mass_kg: 1.0, mu_s: 1.0, mu_k: 0.9, x0_m: 1.02}
  # no singulator in the experiment: the drum stands far downstream
  c1_end_m: 4.0
  c2_entry_m: 4.2
controller:
  sensors:
    lah1: {beams: 200}
  singulation: {use_law_14: false}
  # the step is the test's programme, not a drive fault (as in Example 1)
  drives: {tracking_check: false}
faults:
  - {kind: drive_local_speed, node: 1, speed_m_s: 0.4, at_s: 0.0}
expect:
  - kind: sensor_accuracy
    readings: 50
    from_s: 0.0
    position_offset_max_m: 0.0125
    position_mean_max_m: 0.0029
    position_std_max_m: 0.00205
    velocity_mean_max_m_s: 0.11
    acceleration_mean_max_m_s2: 8.85
    why: >-
      The leading edge is the downstream-most blocked beam: the reading lies up to a
      pitch behind the front (2.5 mm on average), and the chain's latency (under 25 ms)
      carries it 0.4 m/s x 25 ms = 10 mm further behind at speed: an offset of at most
      12.5 mm. What is left once it is removed is the quantization and the offset's
      growth with the speed, and no array of 5 mm beams does better than an ideal one:
      the edge floored to its beam 13 ms late, no noise, no filter. Over 40 poll phases
      and 10 beam offsets that one's mean, std, velocity and acceleration errors
      (absolute, 50 polls) reach at most 1.91 mm, 1.37 mm, 0.073 m/s and 5.9 m/s2; each
      limit is 1.5 x that worst case, room for the chain's filter, noise and timing (2.9
      mm, 2.05 mm, 0.11 m/s, 8.85 m/s2). Table IV's own figures (mean 1.44 mm, std 0.91
      mm, 0.036 m/s, 0.53 m/s2) lie below that ideal array's worst phases, so limits of
      1.5 x the paper's (the position's until December 2026) or at the quantization's
      average (the acceleration's 6.25 m/s2) failed by the poll phase: Table IV failed
      in four of ten real-time runs and at two of twenty phases in virtual time.
      tests/rig/test_sensor_accuracy.py computes the ideal array; docs/scenarios.md,
      "Table IV", gives what the rig's chain reached.
  - kind: no_false_slip_alarm
    why: the box rides the belt
  - kind: real_time
