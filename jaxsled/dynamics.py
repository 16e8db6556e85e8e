"""The vector field of the planar rigid sled: state -> derivative, and the outputs an accelerometer sees.

The paper writes index-3 DAEs with Lagrange multipliers (Eqs. 1-6) for slippers fixed to the body;
with minimal coordinates the same motion has no constraints, so the state is the ODE state

    y = [x, vx, y_c, vy, theta, omega, I_ay2]

x: track position of the centre of mass [m]; y_c: its height above the nominal rail top [m]
(y_c = 0 puts the slippers' lower faces on a flat rail at theta = 0); theta: pitch [rad,
positive nose-up]; I_ay2: the integral of the squared front-slipper vertical acceleration
[m^2/s^3], so that any window's RMS is exact for the integrator, not sampled from an output grid.
"""

from __future__ import annotations

import jax.numpy as jnp

from .contact import two_sided_force
from .friction import friction_force

X, VX, Y, VY, TH, OM, AY2 = range(7)
STATE_SIZE = 7
POSITION_SLOTS = (X, Y, TH)
VELOCITY_SLOTS = (VX, VY, OM)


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
    """Derivative of the state (Newton-Euler with time-varying m, J) and a dict of outputs, SI units."""
    sl, loads = case.slippers, case.loads
    vx, vy, th, om = state[VX], state[VY], state[TH], state[OM]
    xj, xj_dot, z, z_dot, rx, ry = slipper_kinematics(state, case)
    gap = sl.gap_m + case.wear.height(xj)  # worn gap g0 + h(s)
    fn = two_sided_force(case.contact, z, z_dot, gap, sl.stiffness, sl.exponent, sl.damping, sl.dmax_m)
    pressure_MPa = jnp.abs(fn) / sl.area_m2 * 1e-6
    mu = case.friction.mu(pressure_MPa, xj_dot)
    ft = friction_force(fn, xj_dot, mu, case.friction_v_reg_m_s)
    m, J = loads.mass_and_inertia(t)
    thrust = loads.thrust_N(t)
    lift, drag, pitch_down = loads.aero(vx)
    fx = thrust * jnp.cos(th) - drag + jnp.sum(ft)
    fy = thrust * jnp.sin(th) + lift - m * case.gravity_m_s2 + jnp.sum(fn)
    moment = jnp.sum(rx * fn - ry * ft) - pitch_down
    if case.aero_fluctuation is not None:  # off: the same operations, bit for bit, as without the option
        fl = case.aero_fluctuation
        rx_a = fl.xi_m * jnp.cos(th)
        f_aero = fl.force_N(state[X] + rx_a, vx, case.track)
        fy = fy + f_aero
        moment = moment + rx_a * f_aero
    ax, ay, alpha = fx / m, fy / m, moment / J
    a_slip = ay + alpha * rx - om**2 * ry  # vertical acceleration of each slipper point
    a_front = a_slip[0]
    dstate = jnp.stack([vx, ax, vy, ay, om, alpha, a_front**2])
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
    """
    sl = case.slippers
    r = case.track.height(x_m + sl.xi_m)
    a = jnp.stack([jnp.ones_like(sl.xi_m), sl.xi_m], axis=1)
    theta = jnp.linalg.lstsq(a, r)[0][1]
    lift = case.loads.aero(vx_m_s)[0]
    load = jnp.maximum(case.loads.mass(t_s) * case.gravity_m_s2 - lift, 0.0) / sl.count
    sag = jnp.min((load / sl.stiffness) ** (1.0 / sl.exponent))
    y = jnp.max(r - sl.xi_m * theta) - sag
    return jnp.array([x_m, vx_m_s, y, 0.0, theta, 0.0, 0.0])
