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
    position_mean_max_m: 0.00216
    position_std_max_m: 0.00137
    velocity_mean_max_m_s: 0.125
    acceleration_mean_max_m_s2: 6.25
    why: >-
      The leading edge is the downstream-most blocked beam: the reading lies up to a
      pitch behind the front (2.5 mm on average), and the chain's latency (under 25 ms)
      carries it 0.4 m/s x 25 ms = 10 mm further behind at speed: an offset of at most
      12.5 mm (seen 6.1 mm). Once it is removed, the position's mean and std must lie
      within 1.5 x Table IV's (mean 1.44 mm, std 0.91 mm: 2.16 and 1.37 mm; seen 1.47
      and 1.13 mm): what is left is the quantization and the offset's growth with the
      speed. (5) on an edge quantized to d_x = 5 mm makes up to
      2 d_x / T = 0.25 m/s of velocity noise, half of it on average (0.125 m/s; seen
      0.07 m/s); (5) once more on those velocities up to 2 x 0.25 m/s / T = 12.5 m/s2,
      half of it on average (seen 5.4 m/s2).
  - kind: no_false_slip_alarm
    why: the box rides the belt
  - kind: real_time
