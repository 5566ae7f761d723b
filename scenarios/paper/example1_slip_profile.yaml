# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Example 1 of Lee & Foong (Fig. 3/4): a right triangle on C1, the conveyor stepping
# 0.3 -> 1.2 m/s after 40 samples of 40 ms through its first-order lag (tau 0.25 s).
# The step's initial acceleration, 0.9 / 0.25 = 3.6 m/s2, exceeds mu_s g = 2.45 m/s2:
# the triangle slips. The speed programme is the test's, not the controller's: the C1
# drive runs it in local mode (drive_local_speed), as on a commissioning bench.
name: example1_slip_profile
description: Triangle slipping on an accelerating conveyor; profile error of DC-A/B/C
seed: 1
duration_s: 3.0
plant:
  surface: c1
  c1: {tau_s: 0.25, initial_speed_m_s: 0.3}
  objects:
    # A long wedge (0.8 m): its front reaches the LAV (plant x 1.1 m) just before the
    # step, so the LAV images it while the belt accelerates, while it slips (about
    # 1.60-2.15 s: mu_k g = 1.47 m/s2 against the belt's 3.6 m/s2) and after it sticks
    # again.
    - {shape: triangle, length_m: 0.8, height_m: 0.1, mass_kg: 1.0, mu_s: 0.25, mu_k: 0.15, x0_m: 0.65}
  # no singulator in Example 1: the drum stands far downstream
  c1_end_m: 4.0
  c2_entry_m: 4.2
controller:
  singulation: {use_law_14: false}
  # The step is the test's programme run by the drive in local mode, not a drive fault:
  # the controller's tracking check (a conveyor not following its command is a
  # drive-tracking fault) is switched off for this experiment.
  drives: {tracking_check: false}
  # The paper's Example 1 is a simulation at a finer step than its 40 ms experiments:
  # at 40 ms the sum (4a) alone lags an accelerating object by T dv / 2 = 14 mm.
  gateway: {poll_period_s: 0.010, request_timeout_s: 0.008}
faults:
  - {kind: drive_local_speed, node: 1, speed_m_s: 0.3, at_s: 0.0, duration_s: 1.6}
  - {kind: drive_local_speed, node: 1, speed_m_s: 1.2, at_s: 1.6}
expect:
  - kind: slip_detected
    within_s: 0.2
    why: twenty polls at 10 ms; the slip lasts about 0.4 s
  - kind: profile_error
    dc_c_max_m: 0.067
    dc_a_growth: 2.0
    dc_b_steady_m: 0.015
    why: >-
      DC-C's error is the sensor chain's resolution as the controller sees it, worst
      case. The sum of (5) telescopes to (3 E(k-1) - E(k-2)) / 2 at each of its ends,
      each edge quantized to a 5 mm pitch (up to 10 mm per end); the front leaves LAH1
      at about 1.95 s and the sum hands over to the trailing edge, so there are four
      ends: 40 mm. The measured edge lags the object by the chain's latency (20 Hz
      filter 8 ms, ADC conversion 4.5 ms, LAH scan 5 ms, poll phase: under 25 ms), which
      the sum turns into latency x dv = 22.5 mm over the 0.9 m/s step, and (4a) lags by
      T dv / 2 = 4.5 mm at 10 ms: 67 mm (seen: 20-41 mm over eight runs). DC-A must
      reach twice that and still grow. DC-B must hold, once the slip has ended, the
      travel the slip lost (truth) within the encoder's TPDO period (10 ms x 0.9 m/s =
      9 mm) plus (4a)'s lag: 15 mm.
  - kind: real_time
