# TEMPLATE of the defaults for any arm described by a URDF, not a params file for the nodes:
#   adaptive-control params --robot NAME|PATH.urdf > my_arm.yaml
# expands it into the complete parameters of a robot (what the nodes and `simulate --robot`
# use when no file is given), a params file to edit and pass with --params-file.
# ROS 2 parameter file layout, as config/paper.yaml. What is not here comes from the model:
#   bounds.m, bounds.M  the model's default bounds (UrdfModel: theta -/+ max(|theta|, floor))
#   theta_hat0          0, clipped into [m, M]
#   trajectory.*        Trajectory.default_for(model): the paper's family around the middle
#                       of each joint's range, derived from the joint limits
#   q0                  q_d(0), the start of that trajectory
# A number given for a per-joint (K_p, Lambda) or per-parameter (gamma0, gamma_d, a, kappa)
# vector is used for every entry.
/**:
  ros__parameters:
    model:
      # Coulomb sign regularisation sgn_c(v) = tanh(v / v_c); 0 = exact sign.
      v_c: 0.001

sim_plant:
  ros__parameters:
    rate: 1000.0
    saturate: true
    substeps: 10

adaptive_controller:
  ros__parameters:
    law: arteaga_tang
    rate: 1000.0
    # K_p and Lambda per joint from bandwidths (rad/s), so that any arm gets gains that fit
    # its inertia: K_p_i = bandwidth.K_p / (H(home)^-1)_ii, Lambda = bandwidth.Lambda, both
    # capped for the sample period (T lambda_max(H^-1 K_p) <= 0.5, T Lambda <= 0.5). home = the
    # middle of the joint ranges. gamma0 from bandwidth.gamma0, the paper's adaptation gain
    # (SPEC 8), one number for every parameter, raised (a slower adaptation) where the
    # adaptive loop's mode omega_theta = sqrt(lambda_max(H^-1 Y_a Gamma^-1 Y_a^T)) on the
    # trajectory would exceed 0.7 of the Nyquist frequency: a light arm's small inertias make
    # 0.1 far too fast. Set K_p, Lambda, gamma0 to give them directly.
    # (adaptive_control.robots.defaults; docs/theory.md, "Default gains of a new arm")
    bandwidth:
      K_p: 50.0
      Lambda: 10.0
      gamma0: 0.1
    arteaga_tang:
      lambda_f: 1.0
      eps1: 0.01
      eps2: 0.01
      rho1: 2.5
      rho2: 2.5
      lambda2: 2.5
      lambda: 0.005
      gamma_d: 0.1
      a: 0.0
      kappa: 1.001
      l_margin: 0.001
      L_margin: 1.0
      u_margin: 0.001
      U_margin: 1.0
    yao_tomizuka:
      delta: 0.01
      eps: 250.0
      norm: fro
    tomei:
      k_s: 15.0
      k_y: 15.0
      eps: 0.01
    # Baselines (issue 13); see config/paper.yaml for the equations.
    composite:
      lambda_f: 1.0
      R: 1.0
    pd_gravity:
      theta_scale: 1.0
