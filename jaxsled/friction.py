"""Slipper-rail sliding friction: Eq. 8 with a constant coefficient or the mu(PV) law of Eq. 18.

P is the normal pressure |F_n| / A in MPa and V the sliding speed in m/s, so PV is in MPa m/s,
the units in which the paper's Eq. 18 is fitted.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp


class AbstractFriction(eqx.Module):
    """A kinetic friction law mu(P, V)."""

    def mu(self, pressure_MPa, speed_m_s):
        raise NotImplementedError


class ConstantFriction(AbstractFriction):
    """Constant kinetic coefficient (the paper's mu = 0.2 for the computation without wear)."""

    value: float = 0.2

    def mu(self, pressure_MPa, speed_m_s):
        """mu [-], independent of P and V."""
        return jnp.full(jnp.broadcast_shapes(jnp.shape(pressure_MPa), jnp.shape(speed_m_s)), self.value)


class PVFriction(AbstractFriction):
    """Two-exponential law of Eq. 18: mu = a1 exp(-b1 PV) + a2 exp(-b2 PV), PV in MPa m/s."""

    a1: float = 0.1231
    b1: float = 3.889e-4
    a2: float = 0.2994
    b2: float = 1.435e-5

    def mu(self, pressure_MPa, speed_m_s):
        """mu [-] at pressure [MPa] and sliding speed [m/s] (Eq. 18)."""
        pv = pressure_MPa * jnp.abs(speed_m_s)
        return self.a1 * jnp.exp(-self.b1 * pv) + self.a2 * jnp.exp(-self.b2 * pv)


def friction_force(normal_N, slide_speed_m_s, mu, v_reg_m_s):
    """Tangential force [N] of Eq. 8, mu |F_n|, opposing sliding; sign regularised as tanh(v / v_reg)."""
    return -mu * jnp.abs(normal_N) * jnp.tanh(slide_speed_m_s / v_reg_m_s)
