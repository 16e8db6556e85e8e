"""Applied loads and mass properties: thrust T(t), mass m(t), pitch inertia J(t), aero L, D, M_p by Mach.

Tables are interpolated piecewise linearly (the paper's "piecewise interpolation" of its aero
loads); outside a table the end values are held. Units: s, N, kg, kg m^2, N m.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import validate
from .track import FlatSpectrum, synthesize

G_M_S2 = 9.80665  # standard gravity [m/s^2]


def _uniform_step(x):
    """The step of x if it is uniform to 1e-9 relative, else None."""
    steps = np.diff(x)
    return float(steps.mean()) if np.allclose(steps, steps.mean(), rtol=1e-9, atol=0.0) else None


class Table(eqx.Module):
    """Piecewise-linear table y(x) with columns ys (n, k); end values held outside [x[0], x[-1]].

    A uniform abscissa is indexed directly; otherwise one vectorised comparison finds the cell
    (cheap inside an integration loop, unlike a binary-search while loop).
    """

    x: jax.Array
    ys: jax.Array
    step: float | None = eqx.field(static=True)

    @classmethod
    def build(cls, x, *columns):
        x = np.asarray(x, dtype=np.float64)
        ys = np.stack([np.asarray(c, dtype=np.float64) for c in columns], axis=1)
        return cls(jnp.asarray(x), jnp.asarray(ys), _uniform_step(x))

    def __call__(self, q):
        """Interpolated row (k,) at q."""
        n = self.x.shape[0]
        if self.step is not None:
            i = jnp.clip(jnp.floor((q - self.x[0]) / self.step), 0, n - 2).astype(jnp.int32)
        else:
            i = jnp.clip(jnp.sum(q >= self.x) - 1, 0, n - 2)
        i = i.astype(jnp.int32)
        xs = jax.lax.dynamic_slice(self.x, (i,), (2,))
        rows = jax.lax.dynamic_slice(self.ys, (i, jnp.int32(0)), (2, self.ys.shape[1]))
        w = jnp.clip((q - xs[0]) / (xs[1] - xs[0]), 0.0, 1.0)
        return (1.0 - w) * rows[0] + w * rows[1]


class Loads(eqx.Module):
    """Load and mass-property tables of one sled (see `Loads.from_tables` for the checks)."""

    thrust: Table  # t_s -> [thrust_N]
    mass_properties: Table  # t_s -> [mass_kg, inertia_kg_m2]
    aero_table: Table  # mach -> [lift_N, drag_N, pitch_moment_N_m]
    sound_speed_m_s: float = 340.3

    @classmethod
    def from_tables(cls, thrust_t_s, thrust_N, mass_t_s, mass_kg, inertia_kg_m2, aero_mach, lift_N, drag_N,
                    pitch_moment_N_m, sound_speed_m_s=340.3):
        """Validated Loads: abscissae strictly increasing, ordinates finite, mass and inertia > 0, thrust >= 0."""
        t_T = validate.increasing("thrust t_s", thrust_t_s)
        T = validate.positive("thrust_N", validate.finite_array("thrust_N", thrust_N), allow_zero=True)
        t_m = validate.increasing("mass t_s", mass_t_s)
        m = validate.positive("mass_kg", validate.finite_array("mass_kg", mass_kg))
        J = validate.positive("inertia_kg_m2", validate.finite_array("inertia_kg_m2", inertia_kg_m2))
        ma = validate.increasing("aero mach", aero_mach)
        validate.positive("aero mach", ma, allow_zero=True)
        cols = {k: validate.finite_array(k, v) for k, v in
                (("lift_N", lift_N), ("drag_N", drag_N), ("pitch_moment_N_m", pitch_moment_N_m))}
        for name, (x, y) in {"thrust_N": (t_T, T), "mass_kg": (t_m, m), "inertia_kg_m2": (t_m, J),
                             **{k: (ma, v) for k, v in cols.items()}}.items():
            if x.shape != y.shape:
                raise ValueError(f"{name}: {y.size} values for {x.size} abscissae; expected equal lengths")
        validate.positive("sound_speed_m_s", sound_speed_m_s)
        return cls(Table.build(t_T, T), Table.build(t_m, m, J), Table.build(ma, cols["lift_N"], cols["drag_N"],
                   cols["pitch_moment_N_m"]), float(sound_speed_m_s))

    def thrust_N(self, t_s):
        """Thrust along the body axis [N] at time t_s [s] (Fig. 6)."""
        return self.thrust(t_s)[0]

    def mass_and_inertia(self, t_s):
        """Sled mass [kg] (Fig. 3a) and pitch inertia about the centre of mass [kg m^2] (Fig. 3d) at t_s."""
        row = self.mass_properties(t_s)
        return row[0], row[1]

    def mass(self, t_s):
        """Sled mass [kg] at t_s (Fig. 3a)."""
        return self.mass_properties(t_s)[0]

    def aero(self, speed_m_s):
        """Aero lift [N, up], drag [N, rearward] and pitch moment [N m, positive pitch-down] at a speed (Fig. 8)."""
        row = self.aero_table(jnp.abs(speed_m_s) / self.sound_speed_m_s)
        return row[0], jnp.sign(speed_m_s) * row[1], row[2]


AIR_DENSITY_KG_M3 = 1.225  # sea-level standard atmosphere (the track is at ground level)
AERO_STREAM = 1  # random stream of the aero process within a track seed (0 is the rail)


class AeroFluctuation(eqx.Module):
    """Fluctuating vertical aero force of shock reflection from the track bed; off unless a case sets it.

    The paper names shock-wave impact among the sled's excitations (Sec. V); near the ground, shocks
    reflected from the bed make lift and pitch moment reverse and oscillate (Doig, Prog. Aerosp. Sci.
    69, 2014). Modelled as F = q area_m2 n(x + xi_m) [N, up] at body station xi_m [m] (so it heaves
    and pitches the body), q = rho V^2 / 2 the dynamic pressure [Pa] and n(x) a unit-variance random
    process fixed along the track (the bed's features), flat in wavenumber over
    wavelength_m / 2**(octaves / 2) .. wavelength_m * 2**(octaves / 2) [m], drawn by track seed in its
    own random stream; at speed V it fluctuates at V / lambda [Hz]. area_m2 is the RMS force per
    dynamic pressure [m^2]. The realisation n(x) travels with the rail as `TrackProfile.aero_n`.
    """

    area_m2: float
    xi_m: float
    wavelength_m: float
    octaves: float = eqx.field(static=True, default=2.0)
    air_density_kg_m3: float = AIR_DENSITY_KG_M3

    def __check_init__(self):
        for name in ("area_m2", "wavelength_m", "air_density_kg_m3", "xi_m"):
            v = getattr(self, name)
            if isinstance(v, (int, float)) and not (np.isfinite(v) and (v >= 0 if name != "xi_m" else True)):
                raise ValueError(f"AeroFluctuation.{name} = {v}; expected a finite value" +
                                 ("" if name == "xi_m" else " >= 0"))
        if isinstance(self.wavelength_m, (int, float)) and self.wavelength_m <= 0:
            raise ValueError(f"AeroFluctuation.wavelength_m = {self.wavelength_m}; expected > 0")
        if not (np.isfinite(self.octaves) and self.octaves > 0):
            raise ValueError(f"AeroFluctuation.octaves = {self.octaves}; expected > 0")

    def spectrum(self):
        """The unit-variance flat spectrum of n(x) over its wavelength band."""
        half = 2.0 ** (self.octaves / 2)
        return FlatSpectrum(self.wavelength_m / half, self.wavelength_m * half)

    def realise(self, track, seeds, length_m, ds_m, x0_m):
        """The batched track profiles `track` (synthesised on length_m, ds_m, x0_m [m]) with their aero
        process drawn for `seeds` on the same grid."""
        n = synthesize(self.spectrum(), length_m, ds_m, seeds, x0_m=x0_m, stream=AERO_STREAM)
        return eqx.tree_at(lambda t: t.aero_n, track, n, is_leaf=lambda x: x is None)

    def force_N(self, x_m, speed_m_s, track):
        """Vertical force [N, up] at the body station whose track position is x_m [m], at speed_m_s [m/s]."""
        if track.aero_n is None:
            raise ValueError("AeroFluctuation: the track realisation has no aero process; build tracks with "
                             "AeroFluctuation.realise (montecarlo and load_case do)")
        q = 0.5 * self.air_density_kg_m3 * speed_m_s**2
        return q * self.area_m2 * track.aero_n.height(x_m)
