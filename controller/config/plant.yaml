# yaml-language-server: $schema=../../docs/schemas/controller.schema.json
# The real plant: BL20-PG-EN station at its factory address, drives on can0.
# Only gateway.host/port and can.interface/channel/bitrate may differ from the rig's
# variant (the rig derives it with controller.config.with_endpoints).
# Every field, its unit and default: docs/controller.md.
gateway:
  host: 192.168.1.254      # BL20-PG-EN factory default address
  port: 502
  unit_id: 1
  poll_period_s: 0.040     # t_s of the paper
  request_timeout_s: 0.030
  read_function: holding   # FC 3 (FC 4 reads the same image)
  reconnect_initial_s: 0.1
  reconnect_max_s: 2.0
  loss_polls_to_safe_state: 5
  watchdog_preset_ms: null   # e.g. 200: written to 0x1120 at connect; null leaves the station's own
  claim_write_permission: true   # 0x1130 = 1 on each connection: one writer, the controller
  verify_outputs: false          # true: read 0x0800 back after each write
  refused_writes_to_safe_state: 1      # a refused output write: safe state at the next poll
  write_loss_polls_to_safe_state: 5    # other failed output writes tolerated, like reads

station:                   # docs/architecture.md default station
  lah1_leading:  {address: 0x0000, signal_range: 4-20mA, data_format: 16bit-standard}
  lah1_trailing: {address: 0x0001, signal_range: 4-20mA, data_format: 16bit-standard}
  lah2_leading:  {address: 0x0002, signal_range: 4-20mA, data_format: 16bit-standard}
  lah2_trailing: {address: 0x0003, signal_range: 4-20mA, data_format: 16bit-standard}
  lav_leading:   {address: 0x0004, signal_range: 0-10V,  data_format: 16bit-standard}
  lav_trailing:  {address: 0x0005, signal_range: 0-10V,  data_format: 16bit-standard}
  input_start_register: 0x0000
  status_register: 0x0008            # copy of 0x100C after the analog words
  group_diagnostic_register: 0x0009
  group_diagnostic_words: 1
  status_fault_mask: 0xFFF7          # every 0x100C bit but 3 (I/O configuration changed)
  output_register: 0x0800            # slot 3 BL20-4DO
  slip_alarm_bit: 0
  sensor_fault_bit: 1
  running_bit: 2
  safe_state_bit: 3                  # do3 (spare in the default station): safe-state lamp
  running_toggle_s: 0.5              # do2 heartbeat lamp toggles every 0.5 s
  over_mA: 20.2
  under_mA: 3.8
  wire_break_mA: 3.0
  over_V: 10.1

sensors:
  # latency_s: mean age of a reading when polled = BL20 input filter tau 1/(2 pi 20 Hz)
  # = 8.0 ms + half the conversion period (4.5 ms) + half the array's scan period (LAH
  # 5 ms, LAV 7 ms). In the rig a fit of the read LAH1 edge against the truth gives zero
  # mean error at 12.5 ms. Measure it on the line (docs/controller.md).
  # latency_spread_s: how much that age varies from poll to poll (the slip detector's
  # LAH quantization). The module's conversion holds its value for 4.5 ms; the array's
  # scan (5 ms) is held too, but the 20 Hz filter after it smooths that staircase to
  # about a tenth: 5 ms in all.
  lah1: {beams: 120, pitch_m: 0.005, first_beam_m: 0.0, signal_lo: 4.0, signal_hi: 20.0, height_m: 0.05, latency_s: 0.013, latency_spread_s: 0.005}
  lah2: {beams: 120, pitch_m: 0.005, first_beam_m: 0.0, signal_lo: 4.0, signal_hi: 20.0, height_m: 0.01, latency_s: 0.013, latency_spread_s: 0.005}
  lav:  {beams: 128, pitch_m: 0.0025, first_beam_m: 0.0025, signal_lo: 0.0, signal_hi: 10.0, x_m: 0.1, latency_s: 0.014, latency_spread_s: 0.012}
  beta: 2                        # a one-beam extent is noise (a feather, dust, a stuck beam)
  stuck_beam_s: 0.3              # a motionless one-beam reading this long: the beam is stuck

slip:
  estimator: drift
  v_m_m_s: 0.30
  drift_threshold_m: 0.003      # beyond what quantization and the hold spread allow (bench/slip.py: 1.9 mm at 40 ms)
  drift_per_speed_s: 0.003      # + 3 ms x belt speed: the latency compensation's uncertainty
  reference_samples: 5
  smoothing_samples: 1
  jump_m: 0.03
  alarm_hold_s: 1.0
  lah2_settle_s: 0.4             # objects handed over by the drum settle on C2 before LAH2 watches them
  surface_reference: drive       # drive: LAH1 objects against C1's position; lah2: against markers LAH2 sees
  surface_jump_m: 0.1            # lah2 reference: a marker edge step above this is another marker

singulation:
  cycle_s: 1.0
  e_d_m: 0.5
  v_min_m_s: 0.05
  v_max_m_s: 2.0
  tau_s: 0.25
  mu: 0.5
  c1_speed_m_s: 0.30
  c2_speed_m_s: 0.46
  use_law_14: true
  law: 14-lag                    # "14": the paper's law; "14-lag": (14) through C1's lag tau
  trigger_mode: predictive
  trigger_latency_s: 0.0
  front_window: 8
  finger_pitch_counts: 1571        # drum position units per finger: mrad, 4-finger drum (2 pi / 4)
  min_trigger_interval_s: 0.2
  match_tolerance_m: 0.08        # an LAH/LAV sighting within this of a queued object's front is it

can:
  interface: socketcan
  channel: can0
  bitrate: 500000
  options: {}              # extra can.Bus arguments (socketcand: host, port)
  c1_node_id: 1
  c2_node_id: 2
  singulator_node_id: 3
  configure_pdos: true
  tpdo_event_timer_ms: 10
  actuals_inhibit_time_ms: 8     # conveyors' TPDO1/TPDO2 inhibit time: at most one per 8 ms (docs/controller.md)
  heartbeat_producer_ms: 100
  heartbeat_timeout_s: 0.5
  tpdo_timeout_s: 0.25           # TPDO1 older than this: the drive's actual values are stale
  sdo_timeout_s: 0.3
  enable_timeout_s: 2.0
  safe_stop_decel_m_s2: 4.0      # 0x6084 profile deceleration (also the safe-state ramp); < mu g
  profile_accel_m_s2: 4.0        # 0x6083 profile acceleration; below mu g = 4.9 m/s^2: no slip

drives:                          # judging the drives' data (docs/controller.md "Drive data: age and tracking")
  tracking_check: true           # drive-tracking: a conveyor that does not follow its command
  tracking_band_m_s: 0.02        # band max(20 mm/s, 10 %) around what the command implies
  tracking_band_fraction: 0.10
  tracking_lag_s: 0.25           # the belt's first-order lag behind the drive's ramp (paper: tau 0.25 s)
  tracking_window_s: 0.12        # data age (10 ms event timer) and poll phase, with margin
  tracking_fault_s: 0.2          # out of band this long in a row
  tracking_start_s: 2.0          # after a (re)start, wait at most this for the belt to follow
  echo_after_stop_s: 0.5         # safe state: belts commanded to 0 this long before an echo

safety:
  sensor_fault_polls: 2          # a wire break is a sensor fault within two polls
  recovery_healthy_polls: 25
  auto_recover: true
  max_consecutive_overruns: 10

sensor_checks:                   # docs/controller.md, "Sensor checks"
  stale_after_s: 0.2             # image unchanged this long while an edge must move: stale inputs
  stale_min_speed_m_s: 0.1       # from this belt speed a riding edge changes the image every poll
  edge_band_m: 0.010             # LAH1 edge against where the LAV put the object, beyond quantization
  implausible_polls: 3
  fault_recurrences: 3           # an intermittent contact: 3 fault episodes ...
  fault_window_s: 2.0            # ... within 2 s

process:
  # the poll loop under SCHED_FIFO at this priority where the OS allows it (e.g. 20 on a
  # line's IPC); null here: beside the rig's tests, run two at a time on a 2-core
  # machine, FIFO controllers starved the other run (an SDO answer past its 0.3 s)
  realtime_priority: null
log:
  path: null
