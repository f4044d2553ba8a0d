"""chop_drake: the CHOC controller of "ADP-Based H-infinity Optimal Control
of Robot Manipulators With Asymmetric Input Constraints and Disturbances" on
Drake's systems framework.

The block diagram, one module per family of systems:

- ``systems.plant.ScorbotPlant`` (eqs 53-56) and
  ``systems.multibody_plant.MultibodyArmPlant`` (any URDF/SDF arm)
- ``systems.arms``: the robot models (``RobotModel``: the analytic Scorbot,
  ``MultibodyModel``) and the shipped arms
- ``systems.trajectory`` / ``systems.reference``: the reference sources
  (Drake's TrajectorySource over a spline of the IK; joint sines)
- ``systems.disturbance``, ``systems.hardware`` (encoder, PWM, faults)
- ``controllers.feedforward.Feedforward`` (eqs 7, 10)
- ``controllers.critic.ChocCritic`` (eqs 28-39), and
  ``controllers.discrete.DiscreteChoc`` (the 10 ms zoh variant)
- ``controllers.estimator.ParameterEstimator`` (the adaptive CHOC)
- ``controllers.saturation`` (eq 4, Remark 3)
- ``controllers.rac.RacController`` and ``controllers.inverse_dynamics``
  (the baselines)

``diagram.build_diagram(config)`` wires them; ``simulation.simulate(config)``
runs them.
"""

__version__ = "0.1.0"
