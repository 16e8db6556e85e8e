"""The vector field of the planar rigid sled: state -> derivative, and the outputs an accelerometer sees.

The paper writes index-3 DAEs with Lagrange multipliers (Eqs. 1-6) for slippers fixed to the body;
with minimal coordinates the same motion has no constraints, so the state is the ODE state

    y = [x, vx, y_c, vy, theta, omega, I_ay2]

x: track position of the centre of mass [m]; y_c: its height above the nominal rail top [m]
(y_c = 0 puts the slippers' lower faces on a flat rail at theta = 0); theta: pitch [rad,
positive nose-up]; I_ay2: the integral of the squared front-slipper vertical acceleration
[m^2/s^3], so that any window's RMS is exact for the integrator, not sampled from an output grid.

With compliant slippers (`Case.mount`, a model option) the state goes on with each slipper's
deflection above its body point d_j [m], then their rates dv_j [m/s]: 7 + 2 n slots
(`state_size`, `slots`). Without it the state and every operation are those of the rigid model.
"""

from __future__ import annotations

import jax.numpy as jnp

from .contact import two_sided_force
from .friction import friction_force

X, VX, Y, VY, TH, OM, AY2 = range(7)
STATE_SIZE = 7  # the rigid model's state; `state_size(case)` in general
POSITION_SLOTS = (X, Y, TH)
VELOCITY_SLOTS = (VX, VY, OM)


def state_size(case):
    """Number of state slots: 7, plus 2 per slipper with compliant slippers."""
    return STATE_SIZE + (2 * case.slippers.count if case.mount is not None else 0)


def slots(size):
    """(position slots, velocity slots) of a state of `size` slots (the layout above)."""
    n = (size - STATE_SIZE) // 2
    return (POSITION_SLOTS + tuple(range(STATE_SIZE, STATE_SIZE + n)),
            VELOCITY_SLOTS + tuple(range(STATE_SIZE + n, STATE_SIZE + 2 * n)))


def slipper_kinematics(state, case):
    """Track positions [m], face heights above the rail z [m], their rates [m/s] and lever arms [m] of all slippers."""
    sl = case.slippers
    x, vx, yc, vy, th, om = (state[i] for i in (X, VX, Y, VY, TH, OM))
    c, s = jnp.cos(th), jnp.sin(th)
    rx = sl.xi_m * c - sl.eta_m * s  # world-frame lever arm from the centre of mass
    ry = sl.xi_m * s + sl.eta_m * c
    xj = x + rx
    xj_dot = vx - om * ry
    yj = yc + ry - sl.eta_m  # face height relative to its nominal height
    yj_dot = vy + om * rx
    r, dr = case.track.height_and_slope(xj)
    z = yj - r
    z_dot = yj_dot - dr * xj_dot
    return xj, xj_dot, z, z_dot, rx, ry


def evaluate(t, state, case):
    """Derivative of the state (Newton-Euler with time-varying m, J) and a dict of outputs, SI units.

    Compliant slippers: slipper j (mass m_s) obeys m_s (a_j + dv_j') = F_n,j - F_m,j - m_s g, with the
    mount force F_m,j = k d_j + c dv_j acting on the body in place of the contact force and a_j the
    body's vertical acceleration at the slipper's point; the body's heave mass is m - n m_s."""
    sl, loads, mt = case.slippers, case.loads, case.mount
    vx, vy, th, om = state[VX], state[VY], state[TH], state[OM]
    xj, xj_dot, z, z_dot, rx, ry = slipper_kinematics(state, case)
    if mt is not None:
        n = sl.count
        d, dv = state[STATE_SIZE:STATE_SIZE + n], state[STATE_SIZE + n:STATE_SIZE + 2 * n]
        z, z_dot = z + d, z_dot + dv
    gap = sl.gap_m + case.wear.height(xj)  # worn gap g0 + h(s)
    fn = two_sided_force(case.contact, z, z_dot, gap, sl.stiffness, sl.exponent, sl.damping, sl.dmax_m)
    pressure_MPa = jnp.abs(fn) / sl.area_m2 * 1e-6
    mu = case.friction.mu(pressure_MPa, xj_dot)
    ft = friction_force(fn, xj_dot, mu, case.friction_v_reg_m_s)
    m, J = loads.mass_and_inertia(t)
    thrust = loads.thrust_N(t)
    lift, drag, pitch_down = loads.aero(vx)
    if mt is None:
        f_body, m_heave = fn, m
    else:  # the mount carries the slipper's load to the body; the slippers heave on their own
        f_body = mt.stiffness_N_per_m * d + mt.damping_N_s_per_m * dv
        m_heave = m - n * mt.mass_kg
    fx = thrust * jnp.cos(th) - drag + jnp.sum(ft)
    fy = thrust * jnp.sin(th) + lift - m_heave * case.gravity_m_s2 + jnp.sum(f_body)
    moment = jnp.sum(rx * f_body - ry * ft) - pitch_down
    if case.aero_fluctuation is not None:  # off: the same operations, bit for bit, as without the option
        fl = case.aero_fluctuation
        rx_a = fl.xi_m * jnp.cos(th)
        f_aero = fl.force_N(state[X] + rx_a, vx, case.track)
        fy = fy + f_aero
        moment = moment + rx_a * f_aero
    ax, ay, alpha = fx / m, fy / m_heave, moment / J
    a_slip = ay + alpha * rx - om**2 * ry  # vertical acceleration of each slipper point
    if mt is None:
        a_front = a_slip[0]
        dstate = jnp.stack([vx, ax, vy, ay, om, alpha, a_front**2])
    else:
        a_mass = (fn - f_body) / mt.mass_kg - case.gravity_m_s2  # each slipper's vertical acceleration
        a_front = a_mass[0] if mt.accelerometer == "slipper" else a_slip[0]
        dstate = jnp.concatenate([jnp.stack([vx, ax, vy, ay, om, alpha, a_front**2]), dv, a_mass - a_slip])
    out = dict(ay_front_m_s2=a_front, normal_N=fn, friction_N=ft, mu=mu, pressure_MPa=pressure_MPa,
               z_m=z, gap_m=gap, track_x_m=xj, thrust_N=thrust, drag_N=drag, mass_kg=m)
    return dstate, out


def vector_field(t, state, case):
    """d(state)/dt, the diffrax vector field."""
    return evaluate(t, state, case)[0]


def outputs(t, state, case):
    """Outputs at one (t, state): front-slipper a_y [m/s^2], normal forces [N], friction [N], mu, ..."""
    return evaluate(t, state, case)[1]


def rest_state(case, x_m=0.0, vx_m_s=0.0, t_s=0.0):
    """State at track position x_m [m] with speed vx_m_s [m/s], resting on the rail top.

    Pitch follows the least-squares line through the rail heights under the slippers; the body
    is then raised until no slipper penetrates, less the static sag of an even share of the load.
    Compliant slippers start at their static deflection, d = (share - m_s g) / k, the body lowered by it.
    """
    sl = case.slippers
    r = case.track.height(x_m + sl.xi_m)
    a = jnp.stack([jnp.ones_like(sl.xi_m), sl.xi_m], axis=1)
    theta = jnp.linalg.lstsq(a, r)[0][1]
    lift = case.loads.aero(vx_m_s)[0]
    load = jnp.maximum(case.loads.mass(t_s) * case.gravity_m_s2 - lift, 0.0) / sl.count
    sag = jnp.min((load / sl.stiffness) ** (1.0 / sl.exponent))
    y = jnp.max(r - sl.xi_m * theta) - sag
    if case.mount is None:
        return jnp.array([x_m, vx_m_s, y, 0.0, theta, 0.0, 0.0])
    mt = case.mount
    d0 = (load - mt.mass_kg * case.gravity_m_s2) / mt.stiffness_N_per_m * jnp.ones_like(sl.xi_m)
    return jnp.concatenate([jnp.stack([x_m, vx_m_s, y - d0[0], 0.0, theta, 0.0, 0.0]), d0, jnp.zeros_like(d0)])
