"""Wiring of CHOC into the diagram's controller slot (Fig. 1).

state, delta_ref, delta_ref_dot --> ChocCritic --mu_star--> Demultiplexer
    --tau_star--+
                v
Feedforward --tau_a--> tau_a_band (Saturation) --> Adder --> tau_cmd
"""

import numpy as np
from pydrake.systems.primitives import Demultiplexer

from chop_drake.controllers.choc_law import ChocLaw
from chop_drake.controllers.critic import ChocCritic
from chop_drake.controllers.feedforward import Feedforward
from chop_drake.controllers.saturation import (
    add_choc_torque_path,
    tau_a_band,
)


def make_law(config, dtype=np.float64):
    """The ChocLaw of ``config`` (rho and the Riccati start at delta(0);
    the critic's fixed pose, for critic_pose "reference", delta_ref(0))."""
    from chop_drake.diagram import make_trajectory
    from chop_drake.trajectory import joint_reference

    q0 = np.asarray(config.plant.initial_state[:3], dtype=float)
    q_ref0 = joint_reference(
        make_trajectory(config), 0.0, elbow=config.trajectory.elbow
    )[0]
    return ChocLaw(config.choc, q0, dtype=dtype, q_critic=q_ref0)


def add_choc(builder, config, state_port, traj_source):
    """Adds the continuous CHOC; returns diagram.ControllerPorts."""
    from chop_drake.diagram import ControllerPorts

    if config.variant == "zoh":
        from chop_drake.controllers.discrete import add_discrete_choc

        return add_discrete_choc(builder, config, state_port, traj_source)
    law = make_law(config)
    critic = builder.AddSystem(
        ChocCritic(law, law.initial_weights(config.initial_weights))
    )
    critic.set_name("critic")
    ff = builder.AddSystem(Feedforward(law))
    ff.set_name("feedforward")
    for sys in (critic, ff):
        builder.Connect(state_port, sys.GetInputPort("state"))
        for name in ("delta_ref", "delta_ref_dot"):
            builder.Connect(
                traj_source.GetOutputPort(name), sys.GetInputPort(name)
            )
    builder.Connect(
        traj_source.GetOutputPort("delta_ref_ddot"),
        ff.GetInputPort("delta_ref_ddot"),
    )
    for name in ("mu_star", "z", "psi_star_dot"):
        builder.Connect(critic.GetOutputPort(name), ff.GetInputPort(name))
    demux = builder.AddSystem(Demultiplexer([3, 3]))
    demux.set_name("mu_split")
    builder.Connect(critic.GetOutputPort("mu_star"), demux.get_input_port(0))
    c = config.choc
    lo, hi = tau_a_band(config.chi1, config.chi2, c.nu1, c.nu2, c.tau_a_band)
    tau_cmd = add_choc_torque_path(
        builder, ff.GetOutputPort("tau_a"), demux.get_output_port(1), lo, hi
    )
    return ControllerPorts(
        tau_cmd=tau_cmd,
        logs={
            "tau_star": demux.get_output_port(1),
            "psi_star": demux.get_output_port(0),
            "weights": critic.GetOutputPort("weights"),
            "bellman_error": critic.GetOutputPort("bellman_error"),
            "d_hat": critic.GetOutputPort("d_hat"),
            "z": critic.GetOutputPort("z"),
            "tau_a": ff.GetOutputPort("tau_a"),
            "psi_ref": ff.GetOutputPort("psi_ref"),
        },
        systems={"critic": critic, "feedforward": ff, "law": law},
    )
