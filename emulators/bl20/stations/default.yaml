# yaml-language-server: $schema=../../../docs/schemas/station.schema.json
# The default station of docs/architecture.md: a Turck BL20-PG-EN gateway with three modules.
# Reference for every key: docs/gateway.md. Confidence marks as in docs/hardware.md:
# [V] vendor's own document, [A] sibling product (Turck FGEN/TBEN, Eaton XI/ON),
# [I] inferred. Correct [A]/[I] values against the real station (Turck I/O-ASSISTANT or
# the gateway's web server); the code reads them from here.
station: default

gateway:
  # Up to 8 simultaneous Modbus TCP connections [V, BL20-E-GW-EN data sheet].
  max_connections: 8
  # Unit id handling is not documented: null accepts any unit id [I]. A list (e.g. [1])
  # answers only those; other unit ids get exception 0x0B.
  unit_ids: null
  # System and load supply as read at 0x2400 / 0x2401, mV [A register, I value: 24 V].
  usys_mV: 24000
  ul_mV: 24000
  # Gateway identifier 0x1000-0x1006 [A register; I content: "BL20-PG-EN" in ASCII, two
  # characters per word, high byte first, zero padded].
  identifier: [0x424C, 0x3230, 0x2D50, 0x472D, 0x454E, 0x0000, 0x0000]
  # Power-on values of the watchdog preset 0x1120 (ms, 0 = off) [A: default off],
  # connection mode 0x1130 and connection timeout 0x1131 (s, 0 = never). A save
  # (0x113E/0x113F) keeps written values over a reboot.
  watchdog_ms: 0
  # A station commissioned to guard its outputs, not the factory values (0 and 0 [A]):
  # one connection holds write permission, taken with its first write, until it
  # disconnects; any other connection's write is refused with exception 01 [A
  # behaviour; I: that the line's station is set and saved so].
  connection_mode: 1
  # An idle (or half-open) connection is closed after 5 s, so that dead sockets cannot
  # hold the 8 connections, or the write permission, for ever [I: a commissioning
  # choice; the controller polls every 40 ms, 125 times within it].
  connection_timeout_s: 5

slots:
  # Slot 1: the two horizontal line arrays, 4-20 mA [docs/architecture.md].
  - slot: 1
    module: BL20-4AI-U/I
    # Conversion period of the 16-bit delta-sigma ADC: not documented; 4.5 ms is the
    # BL67-4AI sibling's conversion time [A].
    conversion_period_s: 0.0045
    # Input filter, -3 dB at 20 Hz [V].
    filter_cutoff_Hz: 20.0
    channels:
      # 16-bit standard format: 4 mA -> 0x0000, 20 mA -> 0x7FFF [V].
      # wire_break_raw: value read on wire break; undocumented [I]: 0x8000 (the INT16
      # floor an open 4-20 mA loop would convert to).
      - {channel: 0, range: 4-20mA, format: 16bit, signal: lah1_leading_mA, wire_break_raw: 0x8000}
      - {channel: 1, range: 4-20mA, format: 16bit, signal: lah1_trailing_mA, wire_break_raw: 0x8000}
      - {channel: 2, range: 4-20mA, format: 16bit, signal: lah2_leading_mA, wire_break_raw: 0x8000}
      - {channel: 3, range: 4-20mA, format: 16bit, signal: lah2_trailing_mA, wire_break_raw: 0x8000}

  # Slot 2: the vertical line array, 0-10 V; channels 2 and 3 unused [docs/architecture.md].
  - slot: 2
    module: BL20-4AI-U/I
    conversion_period_s: 0.0045  # [A], as slot 1
    filter_cutoff_Hz: 20.0       # [V]
    channels:
      # 0-10 V: 0 V -> 0, 10 V -> 0x7FFF [V]; out of range above 10.1 V [V/A].
      - {channel: 0, range: 0-10V, format: 16bit, signal: lav_leading_V}
      - {channel: 1, range: 0-10V, format: 16bit, signal: lav_trailing_V}
      - {channel: 2, range: 0-10V, format: 16bit, signal: "off"}
      - {channel: 3, range: 0-10V, format: 16bit, signal: "off"}

  # Slot 3: the controller's lamps; do0 is the slip alarm the rig observes
  # [docs/architecture.md]. Bit-packed into the output image at 0x0800 bits 0..3 [A].
  - slot: 3
    module: BL20-4DO-24VDC-0.5A-P
    outputs:
      - {channel: 0, name: slip_alarm}
      - {channel: 1, name: sensor_fault}
      - {channel: 2, name: controller_running}
      - {channel: 3, name: spare}

# Packed input image that results [A order, I layout]: 0x0000-0x0003 slot 1,
# 0x0004-0x0007 slot 2, no digital inputs, 0x0008 copy of status 0x100C,
# 0x0009 group diagnostics (bit n-1 = slot n).
