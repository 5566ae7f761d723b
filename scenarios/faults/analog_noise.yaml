# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Gaussian noise on every analog channel, 0.05 mA rms on the LAHs (0.3 % of the 16 mA
# span, the module's basic error) and 0.03 V rms on the LAV: no false slip alarm, and
# singulation carries on.
name: analog_noise
description: Noise on the analog channels -> no false slip alarm
seed: 12
duration_s: 7.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6}
faults:
  - {kind: noise, signals: [lah1_leading, lah1_trailing, lah2_leading, lah2_trailing], rms: 0.05, at_s: 0.0}
  - {kind: noise, signals: [lav_leading, lav_trailing], rms: 0.03, at_s: 0.0}
expect:
  - kind: no_false_slip_alarm
    why: 0.05 mA is 0.4 of a beam's 0.133 mA; the 20 Hz filter averages it further
  - kind: all_presented
    count: 3
  - kind: real_time
