# A short closed-loop run for the rig's own tests: one box through the sensors.
name: smoke
description: one box on C1, the controller singulating it
duration_s: 4.0
plant:
  objects:
    - {shape: box, length_m: 0.2, height_m: 0.1, x0_m: 0.9}
expect:
  - kind: all_presented
    count: 1
