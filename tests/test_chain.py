"""The serial-chain kernels (systems/arms/chain.py) against the plant's own
CalcMassMatrix, CalcBiasTerm and CalcGravityGeneralizedForces: on every
shipped multibody arm, on a random chain with tilted joint frames, off-
diagonal inertias, a welded tool and rotor inertias, and with the
parameters of a load change; and the plants that are not such a chain,
which keep the plant's calls."""

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from chop_drake.configuration import load_config
from chop_drake.systems.arms.joints import make_parser
from chop_drake.systems.arms.multibody import MultibodyModel
from chop_drake.systems.arms.registry import make_model

RNG = np.random.default_rng(5)


def _plant_terms(model, q, v):
    """H and C v + G from the plant's calls (the model's context)."""
    plant, context = model.plant, model.context
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    return plant.CalcMassMatrix(context), (
        plant.CalcBiasTerm(context)
        - plant.CalcGravityGeneralizedForces(context))


def _check(model, trials=4):
    assert model.chain_reason is None
    for _ in range(trials):
        q = RNG.uniform(-np.pi, np.pi, model.n)
        v = RNG.uniform(-3.0, 3.0, model.n)
        H, h = _plant_terms(model, q, v)
        Hc, hc = model.dynamics(q, v)
        scale = np.abs(H).max()
        np.testing.assert_allclose(Hc, H, rtol=0, atol=1e-13 * scale)
        assert np.array_equal(Hc, Hc.T)
        np.testing.assert_allclose(hc - model.friction(v), h, rtol=0,
                                   atol=1e-13 * np.abs(h).max())
        np.testing.assert_allclose(model.mass_matrix(q), Hc, rtol=0,
                                   atol=1e-15 * scale)
        G = -model.plant.CalcGravityGeneralizedForces(model.context)
        np.testing.assert_allclose(model.bias(q, np.zeros(model.n)), G,
                                   rtol=0, atol=1e-13 * np.abs(G).max())
        np.testing.assert_allclose(model.bias(q, v, gravity=False), h - G,
                                   rtol=0, atol=1e-13 * np.abs(h).max())


@pytest.mark.parametrize("name", ["panda", "puma560", "planar2"])
def test_shipped_arms(name):
    model = make_model(load_config(data=f"robot: {{name: {name}}}").robot)
    _check(model)
    _check(model.scaled(2.0), trials=1)  # the load change's parameters


def _random_chain_urdf(n):
    links, joints = [], []
    for k in range(n + 1):
        m = RNG.uniform(0.5, 3.0)
        # Second moments x, y, z rotated: a physically valid inertia.
        x = RNG.uniform(0.002, 0.02, 3)
        Q, _ = np.linalg.qr(RNG.standard_normal((3, 3)))
        inertia = Q @ np.diag([x[1] + x[2], x[0] + x[2], x[0] + x[1]]) @ Q.T
        c = RNG.uniform(-0.1, 0.1, 3)
        links.append(
            f'<link name="l{k}"><inertial><origin xyz="{c[0]} {c[1]} '
            f'{c[2]}" rpy="0.3 -0.2 0.5"/><mass value="{m}"/><inertia '
            f'ixx="{inertia[0, 0]}" ixy="{inertia[0, 1]}" '
            f'ixz="{inertia[0, 2]}" iyy="{inertia[1, 1]}" '
            f'iyz="{inertia[1, 2]}" izz="{inertia[2, 2]}"/></inertial>'
            '</link>')
    for k in range(n):
        xyz = RNG.uniform(-0.2, 0.3, 3)
        rpy = RNG.uniform(-1.0, 1.0, 3)
        axis = RNG.standard_normal(3)
        axis /= np.linalg.norm(axis)
        joints.append(
            f'<joint name="j{k + 1}" type="revolute"><parent link="l{k}"/>'
            f'<child link="l{k + 1}"/><origin xyz="{xyz[0]} {xyz[1]} '
            f'{xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/><axis '
            f'xyz="{axis[0]} {axis[1]} {axis[2]}"/><limit effort="10" '
            'lower="-3" upper="3" velocity="2"/></joint>'
            f'<transmission name="t{k + 1}"><type>transmission_interface/'
            f'SimpleTransmission</type><joint name="j{k + 1}"><hardware'
            'Interface>EffortJointInterface</hardwareInterface></joint>'
            f'<actuator name="a{k + 1}"><drake:rotor_inertia value='
            f'"{RNG.uniform(1e-5, 1e-4)}"/><drake:gear_ratio value='
            f'"{RNG.uniform(20, 100)}"/></actuator></transmission>')
    tool = ('<link name="tool"><inertial><mass value="0.7"/><inertia '
            'ixx="0.02" ixy="0.001" ixz="0" iyy="0.02" iyz="0" izz="0.01"/>'
            '</inertial></link><joint name="weld" type="fixed"><parent '
            f'link="l{n}"/><child link="tool"/><origin xyz="0 0.1 0.05" '
            'rpy="0.1 0 0"/></joint>')
    return ('<?xml version="1.0"?><robot name="chain" xmlns:drake='
            '"http://drake.mit.edu">' + "".join(links) + "".join(joints)
            + tool + '<joint name="base" type="fixed"><parent link="world"/>'
            '<child link="l0"/><origin xyz="0.1 0 0.2" rpy="0 0.2 0"/>'
            '</joint></robot>')


def _user_plant(urdf):
    plant = MultibodyPlant(0.0)
    make_parser(plant).AddModelsFromString(urdf, "urdf")
    plant.Finalize()
    return plant


def _model(plant):
    n = plant.num_actuators()
    return MultibodyModel.from_plant(plant, torque_lower=[-10.0] * n,
                                     torque_upper=[10.0] * n)


def test_a_random_chain_with_rotors_and_a_welded_tool():
    plant = _user_plant(_random_chain_urdf(7))
    context = plant.CreateDefaultContext()
    assert all(plant.get_joint_actuator(i).calc_reflected_inertia(context)
               > 0.0 for i in plant.GetJointActuatorIndices())
    _check(_model(plant))


def test_plants_off_the_chain_keep_the_plants_calls():
    # A branch: a second revolute joint on the first link.
    urdf = _random_chain_urdf(3).replace(
        "</robot>", '<link name="side"><inertial><mass value="1"/><inertia '
        'ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'
        '</inertial></link><joint name="branch" type="revolute"><parent '
        'link="l1"/><child link="side"/><axis xyz="0 0 1"/><limit '
        'effort="1" lower="-1" upper="1" velocity="1"/></joint>'
        '<transmission name="tb"><type>transmission_interface/Simple'
        'Transmission</type><joint name="branch"><hardwareInterface>Effort'
        'JointInterface</hardwareInterface></joint><actuator name="ab"/>'
        '</transmission></robot>')
    model = _model(_user_plant(urdf))
    assert model.chain_reason is not None
    q, v = RNG.uniform(-1, 1, model.n), RNG.uniform(-1, 1, model.n)
    H, h = _plant_terms(model, q, v)
    Hm, hm = model.dynamics(q, v)
    np.testing.assert_array_equal(Hm, H)
    # A prismatic joint.
    urdf = _random_chain_urdf(2).replace('name="j2" type="revolute"',
                                         'name="j2" type="prismatic"')
    assert "prismatic" in _model(_user_plant(urdf)).chain_reason


def test_a_chain_without_gravity_keeps_the_plants_calls():
    plant = MultibodyPlant(0.0)
    (instance,) = make_parser(plant).AddModelsFromString(
        _random_chain_urdf(3), "urdf")
    plant.gravity_field().set_enabled(instance, False)
    plant.Finalize()
    model = _model(plant)
    assert "gravity" in model.chain_reason
    q = RNG.uniform(-1, 1, model.n)
    _, h = _plant_terms(model, q, np.zeros(model.n))
    np.testing.assert_array_equal(model.bias(q, np.zeros(model.n)), h)


def test_moved_parameters_keep_the_chain():
    """The adaptive CHOC's moved lumped parameters (a scale per body and
    rotor, friction) stay on the chain kernels, equal to the plant's calls
    with those parameters written into its context; the regressor's
    columns equal the plant route's; the initial H is kept."""
    model = _model(_user_plant(_random_chain_urdf(5)))
    lumped = model.lumped
    assert lumped.chain is not None and lumped.rotors
    q, v = RNG.uniform(-1, 1, model.n), RNG.uniform(-1, 1, model.n)
    H0 = model.mass_matrix(q)
    theta = model.parameters * RNG.uniform(0.5, 2.0, lumped.size)
    model.set_parameters(theta)
    assert model.chain_reason is None
    context = model.plant.CreateDefaultContext()
    lumped.apply(theta, context)
    model.plant.SetPositions(context, q)
    model.plant.SetVelocities(context, v)
    H = model.plant.CalcMassMatrix(context)
    h = (model.plant.CalcBiasTerm(context)
         - model.plant.CalcGravityGeneralizedForces(context))
    Hc, hc = model.dynamics(q, v)
    np.testing.assert_allclose(Hc, H, rtol=0, atol=1e-13 * np.abs(H).max())
    np.testing.assert_allclose(hc - model.friction(v), h, rtol=0,
                               atol=1e-13 * np.abs(h).max())
    np.testing.assert_allclose(model.initial_mass_matrix(q), H0, rtol=0,
                               atol=1e-15 * np.abs(H0).max())
    Yp, Yr = model.regressor(q, v)
    lumped.chain = None  # the plant route: a context per body
    Yp_plant, Yr_plant = model.regressor(q, v)
    np.testing.assert_allclose(Yp, Yp_plant, rtol=0,
                               atol=1e-13 * np.abs(Yp_plant).max())
    # H_dot v by central differences at eps = 1e-6 in both.
    np.testing.assert_allclose(Yr, Yr_plant, rtol=0,
                               atol=1e-8 * np.abs(Yr_plant).max())
    # A copy without the chain calls the plant, with theta written.
    np.testing.assert_allclose(model.without_chain().mass_matrix(q), H,
                               rtol=0, atol=1e-13 * np.abs(H).max())


def test_the_kept_mass_matrix_is_a_copy_for_each_caller():
    """MultibodyModel keeps the last H(q) (the critic and the feedforward
    ask at the same q): a caller that writes into its H changes neither
    the next call's nor dynamics()'s, and another q gets its own."""
    model = make_model(load_config(data="robot: {name: puma560}").robot)
    q = RNG.uniform(-1, 1, model.n)
    H = model.mass_matrix(q)
    expected = H.copy()
    H[:] = np.nan
    np.testing.assert_array_equal(model.mass_matrix(q), expected)
    np.testing.assert_array_equal(
        model.dynamics(q, np.ones(model.n))[0], expected)
    assert not np.array_equal(model.mass_matrix(q + 0.1), expected)
    np.testing.assert_array_equal(model.mass_matrix(q), expected)
