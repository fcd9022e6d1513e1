# Calibration of the I/O board's sensors and drives (pe_hybrid::hardware::Calibration).
# Every key is required; unknown keys are an error. Read by the hardware bridge and by
# pe_board_emulator (--hardware FILE). Under a node's parameters this block sits under
# `hardware:`, so a validation error names e.g. `hardware.encoder.counts_per_rev`.
#
# A/D readings are (adc - zero_adc) * per_count over codes 0 .. 2^adc_bits - 1.
# A D/A code c gives at_zero + c (at_full_scale - at_zero) / 2^dac_bits: full scale is the
# value at code 2^dac_bits (one LSB past the top code, as D/A data sheets define it), so a
# symmetric bipolar range has exactly zero at mid-scale. Units: rad, N, m, MPa, A, N m.
#
# A ROS 2 parameter file for the plant bridge (its `hardware:` block); pe_board_emulator
# --hardware reads the same file (or a plain file with the block's keys at the top).
/pe_arm/plant_bridge:
  ros__parameters:
    hardware:
      encoder:
        counts_per_rev: 20000    # counts per joint revolution (5000 lines x4 quadrature) [counts]
        offset_counts: 0         # count at theta = 0, arm hanging [counts]
        direction: 1             # +1: counts increase with theta; -1: they decrease
      load_cell:                 # on the PAM wire; u16 reading
        adc_bits: 16             # A/D resolution [bits], 8..16
        zero_adc: 2000.0         # reading at 0 N [counts] (leaves room for a small negative offset)
        newtons_per_count: 0.2   # sensitivity [N/count]: 0 .. 12.7 kN over the A/D range
        pulley_radius: 0.025     # r [m]: PAM torque = r * wire force (= model pam.pulley_radius)
      pressure_sensor:           # PAM pressure, 0 .. 1 MPa gauge as 1 .. 10 V on a 0 .. 10 V A/D
        adc_bits: 16             # [bits], 8..16
        zero_adc: 6554.0         # reading at 0 MPa [counts] (1 V)
        mpa_per_count: 1.7e-5    # sensitivity [MPa/count]
      supply_sensor:             # supply pressure upstream of the regulator; same sensor type
        adc_bits: 16             # [bits], 8..16
        zero_adc: 6554.0         # [counts]
        mpa_per_count: 1.7e-5    # [MPa/count]
      regulator:                 # proportional pressure regulator set-point D/A
        dac_bits: 16             # [bits], 8..16
        mpa_at_zero: 0.0         # set pressure at code 0 [MPa]
        mpa_at_full_scale: 0.6   # set pressure at full scale [MPa] (= model pam.regulator_max)
      motor:                     # motor driver in current mode, current set-point D/A
        dac_bits: 16             # [bits], 8..16
        amps_at_zero: -10.0      # current at code 0 [A]; 0 A must lie inside the range
        amps_at_full_scale: 10.0 # current at full scale [A]; 0 A is mid-scale (code 32768)
        torque_constant: 0.3     # k_t at the motor shaft [N m/A]
        gear_ratio: 100.0        # motor turns per joint turn: joint torque = 100 * 0.3 * i, +-300 N m
