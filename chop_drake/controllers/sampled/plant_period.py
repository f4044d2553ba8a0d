"""The nominal plant over one sample period, for the sampled design
(:mod:`chop_drake.controllers.sampled.design`): its state after T under a
held torque (RK4) and the linearization of that one-period map.

The number of RK4 substeps follows the plant's stiffness
(:func:`plant_substeps`): a light link behind a viscous damper (a random
7-joint arm's wrist of 4e-4 kg m^2 behind 0.6 N m s) is a mode of
thousands of 1/s, which a fixed count of substeps over a 10 ms period
integrates into an overflow; the design then saw no finite loop at all and
fell back to its smallest Theta scale.
"""

import numpy as np

# RK4 substeps of the plant over one period (the analysis integration):
# at least PLANT_SUBSTEPS, and enough that each substep h keeps
# h * rho(df/dx) <= PLANT_STEP_RHO (a stiff joint, a light link behind a
# viscous damper, overflows RK4 at a fixed count of substeps).
PLANT_SUBSTEPS = 8
PLANT_STEP_RHO = 0.5
# Finite-difference step (relative to the state's scale: rad, rad/s, N*m).
FD_STEP = 1.0e-7


def _plant_period(model, x, tau, T, substeps=PLANT_SUBSTEPS):
    """The nominal model's state after T under the held tau (RK4); NaN
    where the integration overflows (a nearly singular inertia: the model
    is never called with a non-finite state)."""
    n = model.n
    h = T / substeps

    def f(y):
        if not np.all(np.isfinite(y)):
            return np.full(2 * n, np.nan)
        return np.concatenate([y[n:], model.forward_dynamics(
            y[:n], y[n:], tau)])

    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(substeps):
            k1 = f(x)
            k2 = f(x + 0.5 * h * k1)
            k3 = f(x + 0.5 * h * k2)
            k4 = f(x + h * k3)
            x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def _central_difference(f, x):
    """The Jacobian of f at x by central differences (step FD_STEP): its
    column i is (f(x + h e_i) - f(x - h e_i)) / 2h."""
    columns = []
    for i in range(x.size):
        dx = np.zeros(x.size)
        dx[i] = FD_STEP
        columns.append((f(x + dx) - f(x - dx)) / (2 * FD_STEP))
    return np.column_stack(columns)


def plant_substeps(model, q, v, tau, T):
    """The RK4 substeps over T for the plant at x = [q; v] under tau:
    PLANT_SUBSTEPS, or more where the spectral radius rho of the
    continuous dynamics' Jacobian (central differences) asks for it, so
    that h rho <= PLANT_STEP_RHO. On ``random_arm.py 7 3`` (a wrist of
    4e-4 kg m^2 behind 0.6 N m s) rho is about 3,700 /s at the design
    poses: 8 RK4 substeps of a 10 ms period overflow there, and 68-74 keep
    the state within 4e-3 of twice as many."""
    n = model.n
    J = np.zeros((2 * n, 2 * n))
    J[:n, n:] = np.eye(n)
    J[n:] = _central_difference(
        lambda x: model.forward_dynamics(x[:n], x[n:], tau),
        np.concatenate([q, v]))
    rho = float(np.max(np.abs(np.linalg.eigvals(J))))
    if not np.isfinite(rho):
        return PLANT_SUBSTEPS
    return max(PLANT_SUBSTEPS, int(np.ceil(T * rho / PLANT_STEP_RHO)))


def plant_linearization(model, q, v, tau, T):
    """(A, B) of the nominal plant's one-period map x+ = A x + B tau at
    x = [q; v] and held tau (central differences, RK4 with
    :func:`plant_substeps`)."""
    x0 = np.concatenate([q, v])
    tau = np.asarray(tau, dtype=float)
    k = plant_substeps(model, q, v, tau, T)
    A = _central_difference(lambda x: _plant_period(model, x, tau, T, k), x0)
    B = _central_difference(lambda u: _plant_period(model, x0, u, T, k), tau)
    return A, B
