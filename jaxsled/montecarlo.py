"""Monte-Carlo windows over track realisations: batched Mach-5 windows and their RMS statistics.

A window starts at speed vx_m_s at time t_s of the paper run (mass, thrust and aero follow t and
vx), resting on a freshly synthesised rail segment of its own seed, settles for settle_s (not
scored), and scores the RMS front-slipper a_y over the rest from the integrated state.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import dynamics, solve
from .loads import G_M_S2
from .track import synthesize


class Window(eqx.Module):
    """A scored window: start time t_s [s], speed vx_m_s [m/s], duration_s, unscored settle_s [s]."""

    t_s: float = 9.2
    vx_m_s: float = 1700.0
    duration_s: float = 0.2
    settle_s: float = 0.02
    margin_m: float = 20.0


def window_tracks(case, window, seeds, ds_m=0.05):
    """One rail segment per seed, long enough for the window, from the case's spectrum."""
    if case.spectrum is None:
        raise ValueError("window_tracks: the case has no track spectrum; pass tracks explicitly")
    length = window.vx_m_s * window.duration_s * 1.05 + 2 * window.margin_m
    return synthesize(case.spectrum, length, ds_m, seeds, x0_m=-window.margin_m)


def window_states(case, window, tracks):
    """Initial states (B, 7): resting on each segment at x = 0 with speed vx_m_s."""
    def one(track):
        c = eqx.tree_at(lambda c: c.track, case, track)
        return dynamics.rest_state(c, 0.0, window.vx_m_s, window.t_s)

    return jax.vmap(one)(tracks)


def window_rms_g(case, window, seeds, scheme=None, tracks=None):
    """RMS front a_y [g] of each seed's window (NumPy array), checked like `simulate`."""
    tracks = window_tracks(case, window, seeds) if tracks is None else tracks
    y0s = window_states(case, window, tracks)
    t0 = window.t_s
    ts_save = jnp.array([t0 + window.settle_s, t0 + window.duration_s])
    ts, ys = solve.simulate_batch(case, tracks, y0s, t0, t0 + window.duration_s, scheme=scheme,
                                  save=solve.SaveTimes(ts_save))
    i2 = np.asarray(ys)[:, :, dynamics.AY2]
    return np.sqrt((i2[:, 1] - i2[:, 0]) / (window.duration_s - window.settle_s)) / G_M_S2


def mean_and_se(values):
    """Mean and standard error of the mean of a 1-D sample."""
    v = np.asarray(values, dtype=float)
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else float("nan")
