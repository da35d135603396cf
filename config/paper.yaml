# The paper's Section IV simulation (Arteaga & Tang 2002), SPEC.md sections 2, 3 and 8.
# ROS 2 parameter file: `--ros-args --params-file config/paper.yaml` for the nodes, and
# `adaptive-control simulate --params config/paper.yaml` for the offline simulator.
# Angles in the trajectory block are in degrees (suffix _deg); everything else is SI.
# Deployment data only: the type, unit, range and description of each parameter, and the
# nodes' other defaults (watchdog, guard, input limits, plant mode, ...), are in the nodes'
# schemas (adaptive_control/config/; reference: docs/parameters.md).
/**:
  ros__parameters:
    # Reyes-Kelly two-link direct-drive arm, theta = [t1 .. t9] (SPEC 2).
    # t1-t3 kg m^2, t4 t5 N m, t6 t7 N m s/rad, t8 t9 N m.
    # t6, t7, t9 are reconstructions (SPEC 9); t8 = M_8 / 10 = 7.6095 from the paper.
    model:
      theta: [2.351, 0.084, 0.102, 38.465, 1.825, 2.288, 0.175, 7.6095, 1.734]
      # Coulomb sign regularisation sgn_c(v) = tanh(v / v_c); 0 = exact sign.
      v_c: 0.001
    joints: [joint1, joint2]
    # Actuator limits of the real arm (N m), SPEC 2; reconstructions (SPEC 9).
    tau_max: [150.0, 15.0]

sim_plant:
  ros__parameters:
    rate: 1000.0
    q0: [0.0, 0.0]
    q_dot0: [0.0, 0.0]
    saturate: true
    # RK4 sub-steps per controller period (the smooth Coulomb term is stiff near v = 0).
    substeps: 10

adaptive_controller:
  ros__parameters:
    law: arteaga_tang
    rate: 1000.0
    # Desired trajectory q_d_i = (k_i1 + k_i2 sin(w_i t)) (1 - exp(-k_ei t^3)), SPEC 3.
    # w is lost in the paper's text: 4 and 3 rad/s (SPEC 3); k22 = 125 deg as printed.
    trajectory:
      k1_deg: [45.0, 60.0]
      k2_deg: [10.0, 125.0]
      w: [4.0, 3.0]
      k_e: [2.0, 1.8]
    # Common to the three laws (SPEC 8).
    K_p: [150.0, 50.0]
    Lambda: [13.34, 66.66]
    gamma0: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
    # theta_hat(0); the paper starts from the lower bound m = 0.
    theta_hat0: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # Known parameter bounds m_i <= theta_i <= M_i (M_i = 10 theta_i, SPEC 8).
    bounds:
      m: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      M: [23.51, 0.84, 1.02, 384.65, 18.25, 22.88, 1.75, 76.095, 17.34]
    # Law A: Arteaga & Tang (3), (6)-(12).
    arteaga_tang:
      lambda_f: 1.0
      eps1: 0.01
      eps2: 0.01
      rho1: 2.5
      rho2: 2.5
      lambda2: 2.5
      lambda: 0.005
      gamma_d: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
      a: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      kappa: [1.001, 1.001, 1.001, 1.001, 1.001, 1.001, 1.001, 1.001, 1.001]
      # l_i = m_i - l_margin, L_i = m_i - L_margin, u_i = M_i + u_margin, U_i = M_i + U_margin.
      l_margin: 0.001
      L_margin: 1.0
      u_margin: 0.001
      U_margin: 1.0
    # Law B: Yao & Tomizuka (27)-(29); delta and eps as printed.
    yao_tomizuka:
      delta: 0.01
      eps: 250.0
      # Norm used for ||Y_a||: fro (an upper bound of the 2-norm) or 2.
      norm: fro
    # Law C: Tomei (30)-(31); k = 15 printed for both gains.
    tomei:
      k_s: 15.0
      k_y: 15.0
      eps: 0.01
    # Baselines (issue 13); they share K_p, Lambda, gamma0, theta_hat0 and the bounds above.
    # Slotine & Li 1987: no gains of its own (tau = Y_a theta_hat - K_p s, law B's projection).
    # Composite adaptation (Slotine & Li 1989), constant gain Gamma = diag(gamma0).
    composite:
      # pole of the torque filter W(s), as arteaga_tang.lambda_f
      lambda_f: 1.0
      # weight R of the prediction error in theta_hat_dot = -Gamma^-1 (Y_a^T s + R Y_f^T eps)
      # (R = 0 is Slotine-Li; 10 s at 1 kHz: ||theta_tilde|| 6.5 against Slotine-Li's 32)
      R: 1.0
    # PD + gravity compensation: tau = g(q; theta_nom) - K_p s, theta_nom = theta_scale theta.
    pd_gravity:
      theta_scale: 1.0
    # Computed torque with the true parameters (model.theta): K_p, Lambda only.
