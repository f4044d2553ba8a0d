# Scorbot-ER, 3 joints: the CHOC paper's model (Section IV, eqs 52-56;
# chop_drake/systems/arms/scorbot_params.py), realised by scorbot_er.urdf
# (derivation in chop_drake/systems/arms/scorbot_urdf.py). Friction sigma8..10 (viscous) and sigma11..13
# (Coulomb, symmetric), torque bounds -0.8 / 0.9 N m: the paper's. They act on
# the paper's delta coordinates (delta3 = q2 + q3 is the absolute forearm
# angle; the URDF's elbow angle is relative): the controller maps them to the
# URDF joints listed here. With the load doubled the paper's bounds hold the
# static gravity + Coulomb load with margins of 5.9x or more (models/ARMS.md).
# Joint limits: the URDF joints are continuous; these generous limits are
# roughly the Scorbot-ER's mechanical ranges (base +-155 deg, shoulder -35 to
# +130 deg, relative elbow +-130 deg; not checked against a datasheet) and
# contain the paper's start and 25 s circle (q2 in [0.64, 1.03], q3 in
# [-1.72, -1.01]) with 0.3 rad to spare. No joint_sine scenario: the Scorbot
# follows the paper's Cartesian circle, configured elsewhere.
urdf: scorbot_er.urdf       # file in models/
end_effector: tool          # frame of the URDF at the forearm tip
joints: [yaw, shoulder, elbow]  # actuated joints in controller order (URDF elbow relative)
friction:                   # joint-side (delta coordinates), added outside MultibodyPlant
  viscous: [0.52, 0.52, 0.52]          # N m s/rad: sigma8..10
  coulomb: [0.019, 0.018, 0.018]       # N m, magnitude for v > 0: sigma11..13
  coulomb_negative: [0.019, 0.018, 0.018]  # N m, magnitude for v < 0 (symmetric)
  coulomb_epsilon: 0.01     # rad/s: Coulomb term uses tanh(v / eps)
torque_bounds:
  lower: [-0.8, -0.8, -0.8]  # N m, per joint: the paper's
  upper: [0.9, 0.9, 0.9]     # N m, per joint: the paper's (asymmetric)
joint_limits:
  lower: [-2.7, -0.6, -2.3]  # rad (the URDF joints are continuous)
  upper: [2.7, 2.3, 2.3]     # rad
scenario: null              # none: the paper's Cartesian circle is used instead
