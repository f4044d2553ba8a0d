"""chop_drake: the CHOC controller of "ADP-Based H-infinity Optimal Control
of Robot Manipulators With Asymmetric Input Constraints and Disturbances" on
Drake's systems framework.

The block diagram, one module per family of systems:

- ``plant.ScorbotPlant`` (eqs 53-56), ``multibody.MultibodyScorbotPlant``
- ``trajectory.IKTrajectorySource`` (eq 57 through ``kinematics``)
- ``controllers.feedforward.Feedforward`` (eqs 7, 10)
- ``controllers.critic.ChocCritic`` (eqs 28-39)
- ``controllers.saturation`` (eq 4, Remark 3)
- ``disturbance.DisturbanceSource``
- ``controllers.rac.RacController`` (the baseline)

``diagram.build_diagram(config)`` wires them; ``simulation.simulate(config)``
runs them.
"""

__version__ = "0.1.0"
