"""chop_drake: the CHOC controller of "ADP-Based H-infinity Optimal Control
of Robot Manipulators With Asymmetric Input Constraints and Disturbances" on
Drake's systems framework.

The block diagram, one module per family of systems:

- ``plant.ScorbotPlant`` (eqs 53-56), ``multibody.MultibodyScorbotPlant``
- ``trajectory.make_spline_trajectory_source`` (the default: Drake's
  TrajectorySource over a spline of the IK) and
  ``trajectory.IKTrajectorySource`` (eq 57 through ``kinematics``)
- ``controllers.feedforward.Feedforward`` (eqs 7, 10)
- ``controllers.critic.ChocCritic`` (eqs 28-39), and
  ``controllers.discrete.DiscreteChoc`` (the 10 ms zoh variant)
- ``controllers.saturation`` (eq 4, Remark 3)
- ``disturbance.DisturbanceSource``
- ``controllers.rac.RacController`` (the baseline)

``diagram.build_diagram(config)`` wires them; ``simulation.simulate(config)``
runs them.
"""

__version__ = "0.1.0"
