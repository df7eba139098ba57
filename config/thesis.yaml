# The thesis's gait (Özyurt 2005, section 4.2, as the code had it before the feasible gait became the
# default): pass as --walker-config / --params. Every number here is the old default, so a run with this
# file reproduces the old recorded data bit for bit (test/test_gait_preview.py compares digests).
/**:
  ros__parameters:
    gait:
      reference: thesis
      o1_height: 0.80
      start_speed: 0.3
      start_stride: 0.2
      start_o1_behind_heel: 0.10
      heel_rise: 0.03
      heel_strike: reinit
    opc:
      dt_ss: 0.02
    computed_torque:
      distribution: min_norm
