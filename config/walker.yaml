# Walker, controller and simulation parameters (ROS 2 parameter-file format).
# Every node reads the section it needs; the in-process runner reads all of it.
# Units: SI (kg, m, s, rad, N, N·m). Symbols follow Özyurt (2005).
/**:
  ros__parameters:
    walker:
      mass: 56.0            # m, total body mass [kg]
      height: 1.60          # h, body height [m]
      gravity: 9.81         # g [m/s^2], along -z
      # Anthropometric fractions (Tables 2.4, 2.6, 2.7): mass fractions of m, lengths of h.
      mass_fraction:
        hat: 0.678          # m1
        thigh: 0.100        # m4 = m5
        shank: 0.0465       # m6 = m7
        foot: 0.0145        # m10 = m11
      length_fraction:
        hip_width: 0.191    # a1 (hip to hip); a1l = a1r = a1/2
        thigh: 0.245        # a4 = a5
        shank: 0.246        # a6 = a7
        ankle_height: 0.039 # a10 = a11
        foot_length: 0.152  # d10 = d11 (heel to toe joint)
      hat_com_fraction: 0.5 # c1 = 0.5 a1, above O1
      # Principal inertias about the mass centres, body axes [kg m^2] (Table 2.5), for the
      # reference body below; other sizes scale with m h^2.
      inertia_reference: {mass: 56.0, height: 1.60}
      inertia:
        hat: [1.5139, 1.2851, 0.3594]
        thigh: [0.07679, 0.07679, 0.00977]
        shank: [0.03465, 0.03465, 0.00208]
        foot: [0.00049, 0.00361, 0.00384]
    gait:
      # Lengths below are for reference_height; with scale_with_height they scale with the
      # body height h (speeds and times with sqrt(h / reference_height)).
      reference_height: 1.60
      scale_with_height: true
      start_phase: LDS
      # reference: preview (default; the feasible gait, gait/zmp_reference.py, docs/contact.md:
      # whole-body CoM from ZMP preview control over the footsteps, swing foot kept flat) |
      # thesis (section 4.2 as gait/reference.py; config/thesis.yaml restores the thesis's numbers)
      reference: preview
      t_ss: 0.50              # preview: single-support duration [s]
      t_ds: 0.25              # preview: double-support duration [s]
      heel_rise_delay: 0.06   # preview: the pivoting heel's height reference (at t + opc.dt_ds) leaves the
                              # ground this long into double support [s]: the heel rests while the landing foot loads
      footstep_length: 0.30   # preview: heel-to-heel step length (stance heel -> landing heel) [m]
      zmp_heel: 0.30          # preview: SS ZMP starts this far along the sole (fraction of d10) ...
      zmp_toe: 1.10           # ... and ends here (> 1: on the toe pad the trailing foot stands on in DS)
      ds_zmp_settle: 0.80     # preview: the DS ZMP reaches the leading foot at this fraction of t_ds
      preview_time: 1.6       # preview: horizon of the ZMP preview [s]
      preview_r: 1.0e-6       # preview: weight of the CoM jerk (ZMP error weight 1)
      heel_strike: impact     # DS entry velocities: impact (plastic impact of the landing foot, gait/impact.py:
                              # never adds energy) | reinit (the thesis's pseudo-inverse of the HAT twist)
      swing_zmp_gain: 1.0     # preview: the swing leg's ZMP share in the plan (1 = the pendulum estimate; 0 = cart-table only)
      swing_ramp: 0.3         # preview: the swing heel's forward speed ramps up and down over this fraction of its travel
      swing_flat_by: 0.6      # preview: the swing foot is flat (pitch, roll 0) from this fraction of the swing
      o1_height: 0.74         # O1 reference line height [m]
      speed_ss: 0.2           # O1/G1 reference speed in single support [m/s]
      speed_ds: 0.6           # ... in double support [m/s]
      step_length: 0.4        # swing-heel travel along x in one swing [m]
      swing_height: 0.06      # maximum swing-heel height [m]
      swing_advance: 0.09     # pelvis advance u = X_O1 over which the swing completes [m]
      touchdown_depth: 0.0005 # the heel path ends this far below ground, so contact is reached [m]
      heel_rise: 0.06         # double support: the pivoting heel is lifted towards this height [m]
      heel_rise_time: 0.25    # ... within this time [s]
      speed_blend_time: 0.15  # reference speed blends to the phase's speed within this time [s]
      start_speed: 0.45       # O1 forward speed in the starting posture [m/s]
      stance_half_width: 0.08   # |y| of each heel in the starting posture [m]
      start_stride: 0.3       # heel-to-heel distance in the starting LDS posture [m]
      start_o1_behind_heel: 0.03  # front heel ahead of O1 at the start [m]: where a steady walk enters
                                  # double support (its mass centre over the trailing toe pad)
    phase_selector:
      heel_contact_height: 0.001   # heel on the ground when z <= this [m]
      heel_o1_distance: 0.02       # DS->SS when heel - O1 (x) <= this [m] (gait.reference: thesis; the
                                   # feasible gait computes it from its plan, gait/zmp_reference.py)
    opc:
      dt_ss: 0.06              # prediction range in single support [s]
      dt_ds: 0.05              # ... in double support [s]
      # H = diag(h), R = dt^2 diag(r), S = 4 dt^4 diag(s)  (eqs. 3.136-3.149)
      h_ss: [1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 1.0, 1.0, 1.0]   # O1 xyz, swing heel xyz, G1 xyz
      r_ss: [0.1, 0.1, 0.1, 0.2, 0.2, 0.2, 0.1, 0.1, 0.1]
      s_ss: [1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4]
      h_ds: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]                  # O1 xyz, G1 xyz
      r_ds: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
      s_ds: [1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4]
      s_ds_pivot: [1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6]   # pivot leg (loop-completed)
      ds_mode: constrained     # constrained (default, see control/opc.py) | thesis (literal 3.4.2)
      # the feasible gait's outputs (gait.reference: preview; gait/zmp_reference.py), same s:
      # SS: com x y, O1 z, hat x y (G1 - O1), swing heel xyz, swing foot pitch, roll; DS: the first five,
      h_ss_zmp: [1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0]
      r_ss_zmp: [0.1, 0.1, 0.1, 0.1, 0.1, 0.2, 0.2, 0.2, 0.2, 0.2]
      # DS last: the pivoting heel's height (low weight, as h_ds_heel)
      h_ds_zmp: [1.0, 1.0, 1.0, 1.0, 1.0, 0.05]
      r_ds_zmp: [0.1, 0.1, 0.1, 0.1, 0.1, 0.005]
      h_ds_heel: 0.05          # push-off: weight of the pivot-heel height term
      r_ds_heel: 0.005
    resolved_acceleration:
      # Alternative law (control/resolved_acceleration.py): a_des = a_ff + Kp (p* - p) +
      # Kd (v* - v), reference moved from t + dt to t. Task order SS: O1 xyz, swing heel xyz,
      # G1 xyz; DS: O1 xyz, G1 xyz, pivot heel z.
      kp_ss: [900.0, 900.0, 900.0, 2500.0, 2500.0, 2500.0, 900.0, 900.0, 900.0]   # [1/s^2]
      kd_ss: [60.0, 60.0, 60.0, 100.0, 100.0, 100.0, 60.0, 60.0, 60.0]            # [1/s]
      w_ss: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]                      # task weights
      kp_ds: [400.0, 400.0, 400.0, 400.0, 400.0, 400.0, 400.0]
      kd_ds: [40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0]
      w_ds: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.05]   # last: pivot-heel push-off (low weight)
      damping: 0.01            # lambda of the damped pseudo-inverse
      kp_posture: 25.0         # null-space posture PD towards the phase-start angles [1/s^2]
      kd_posture: 10.0         # [1/s]
      feedforward: true        # a_ff from the reference stream
    computed_torque:
      # W = diag(w) in the order theta2..theta13 (double support, eqs. 3.123-3.135)
      weights: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
      power_weight: 0.0        # W_k = w_k (1 + power_weight * qd_k^2)
      stage: ""                # '' = this stage; package.module:Class (or an entry point of group
                               # humanoid_gait.torque_stages) built as Class(model, cfg), compute(phase, q, qd, u)
      # Double support: min_norm = the thesis's 1/2 T'WT (3.123-3.135); contact_qp = among the same
      # torques, those whose ground wrenches lie in both feet's contact cones, the load ramped
      # from the trailing to the leading foot (control/contact_distribution.py, docs/contact.md).
      distribution: contact_qp
      contact_qp:
        solver: daqp             # daqp | quadprog | proxsuite | osqp (scripts/bench_ds_qp.py)
        load_weight: 100         # rho [m^2]: 1 N off the ramp costs as much as 10 N m of W-norm
        load_weight_elastic: 1.0   # ... in the elastic solve (rows cannot all hold): the cones first
        max_load_rate: 0.09      # load change of a foot per tick, fraction of body weight (issue: 0.1)
        exit_load: 0.03          # the trailing foot's load on its last DS tick at most [BW]
        cop_margin: 0.005        # the QP's rectangles are this much smaller on every side [m]
        friction_fraction: 0.95  # of mu (yaw bound) and of mu/sqrt(2) (friction pyramid)
        normal_force_factor: 1.05   # f_z >= this x contact.min_normal_force
        slack_weight: [1000.0, 10.0]   # rho_1 [N m^2/N], rho_2 [m^2] of the slack (N) when rows cannot hold
        load_priority: 10.0      # the load rows' slack costs this many times a cone row's
    contact:
      # Ground contact of the feet (dynamics/contact.py, docs/contact.md): rigid rectangles with
      # Coulomb friction, checked every tick (Caron, Pham & Nakamura 2015).
      mu: 0.6                  # friction coefficient
      foot_breadth: 0.055      # sole breadth b as a fraction of h (Drillis & Contini, Winter table 4.1)
      toe_length: 0.2          # toe segment, toe joint to toe tip, as a fraction of d10
      min_normal_force: 0.02   # smallest normal force of a foot in contact, fraction of body weight
      check: report            # off | report | fail (fail: the run stops at the first violation)
    simulation:
      controller: opc          # opc | resolved_acceleration | package.module:Class | entry-point name
      switch: ""               # switch the law mid-run: "TICK:LAW,TICK:LAW" (runner/switching.py); "" = never
      dt: 0.01                 # fixed step [s]
      integrator: euler        # euler (ode1) | rk4
      substeps: 1              # internal plant substeps per tick
      loop_tolerance: 1.0e-12  # double-support loop closure projected below this [m]
      rank_tolerance: 1.0e-9   # relative singular-value cut-off of the rank-revealing solves
      max_joint_speed: 100.0   # a joint faster than this [rad/s] stops the run (diverging)
      loop_failure: 1.0e-6     # a loop-closure error above this [m] stops the run
      # the contract monitor (control/contract.py): a law's command that the loop does not realise
      # (|qdd - u|) or that violates the loop closure (|Phi u + gamma|) by more than this stops the
      # run [rad/s^2, m/s^2]; 0 = off
      contract_tolerance: 1.0e-3
