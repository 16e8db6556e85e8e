"""The Case pytree: slippers and their contacts, friction, loads, track, wear; loading and validation.

A Case is a frozen `eqx.Module`; every array leaf is float64 and in SI units. Build one with
`load_case` (a case folder of CSV/JSON files, such as the built-in `dang2022`) or with
`Case(...)` from validated parts. Slipper 0 is the front slipper, where the accelerometer sits.
"""

from __future__ import annotations

import json
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import validate
from .contact import ExactContact, SmoothContact
from .friction import AbstractFriction, ConstantFriction, PVFriction
from .loads import G_M_S2, Loads, Table
from .track import TrackProfile, TrackSpectrum, synthesize

DATA_DIR = Path(__file__).parent / "data"


class Slippers(eqx.Module):
    """N slippers rigidly fixed to the body, each in a two-sided clearance contact with the rail head.

    xi_m, eta_m: body-fixed offsets of the slipper's lower face from the centre of mass [m]
    (xi forward, eta up, so eta < 0 below the centre of mass); gap_m: vertical clearance [m];
    stiffness: K [N/m^e]; exponent: e [-]; damping: c [N s/m]; dmax_m: DMAX [m]; area_m2: A [m^2].
    """

    xi_m: jax.Array
    eta_m: jax.Array
    gap_m: jax.Array
    stiffness: jax.Array
    exponent: jax.Array
    damping: jax.Array
    dmax_m: jax.Array
    area_m2: jax.Array

    @classmethod
    def from_arrays(cls, xi_m, eta_m, gap_m, stiffness, exponent, damping, dmax_m, area_m2):
        """Validated Slippers; scalars broadcast to the number of slippers given by xi_m."""
        xi = validate.finite_array("slippers.xi_m", xi_m)
        n = xi.size
        out = {"xi_m": xi, "eta_m": validate.finite_array("slippers.eta_m", np.broadcast_to(eta_m, (n,)))}
        for name, val, zero_ok in (("gap_m", gap_m, False), ("stiffness", stiffness, False),
                                   ("exponent", exponent, False), ("damping", damping, True),
                                   ("dmax_m", dmax_m, False), ("area_m2", area_m2, False)):
            arr = np.asarray(val, dtype=np.float64)
            if arr.ndim > 1 or (arr.ndim == 1 and arr.size not in (1, n)):
                raise ValueError(f"slippers.{name}: {arr.size} values for {n} slippers; expected 1 or {n}")
            out[name] = validate.positive(f"slippers.{name}", np.broadcast_to(arr, (n,)).copy(), allow_zero=zero_ok)
        if np.any(out["exponent"] < 1.0):
            raise ValueError(f"slippers.exponent: {out['exponent']}; expected e >= 1 (Eq. 7)")
        return cls(**{k: jnp.asarray(v) for k, v in out.items()})

    @property
    def count(self):
        return self.xi_m.shape[-1]


class WearProfile(eqx.Module):
    """Slipper wear height h(s) [m] against sliding distance s [m]; the worn gap is gap_m + h(s)."""

    table: Table

    @classmethod
    def from_table(cls, s_m, h_m):
        s = validate.increasing("wear.s_m", s_m)
        h = validate.positive("wear.h_m", validate.finite_array("wear.h_m", h_m), allow_zero=True)
        if s.shape != h.shape:
            raise ValueError(f"wear.h_m: {h.size} values for {s.size} positions; expected equal lengths")
        return cls(Table.build(s, h))

    @classmethod
    def none(cls):
        return cls(Table.build(np.array([0.0, 1.0]), np.array([0.0, 0.0])))

    def height(self, s_m):
        """Wear height [m] at sliding distance s_m [m] (linear interpolation, end values held)."""
        return jax.vmap(self.table)(jnp.atleast_1d(s_m))[..., 0].reshape(jnp.shape(s_m))


class Case(eqx.Module):
    """Everything one simulation needs, SI units throughout.

    contact: ExactContact (Eq. 7) or SmoothContact(width_m); friction: a friction law;
    friction_v_reg_m_s: sliding speed [m/s] over which the friction sign is regularised (tanh);
    t_end_s: end of the powered run [s] (the paper's t_total).
    """

    slippers: Slippers
    loads: Loads
    track: TrackProfile
    friction: AbstractFriction = ConstantFriction(0.2)
    contact: ExactContact | SmoothContact = ExactContact()
    wear: WearProfile = eqx.field(default_factory=WearProfile.none)
    gravity_m_s2: float = G_M_S2
    friction_v_reg_m_s: float = 0.01
    t_end_s: float = 9.475
    spectrum: TrackSpectrum | None = None

    def with_gap(self, gap_m):
        """The same case with every slipper's gap set to gap_m [m] (scalar or one per slipper)."""
        gap = jnp.broadcast_to(jnp.asarray(gap_m, dtype=jnp.float64), self.slippers.gap_m.shape)
        return eqx.tree_at(lambda c: c.slippers.gap_m, self, gap)


def _friction_from(spec):
    law = spec.get("law", "constant")
    if law == "constant":
        return ConstantFriction(float(spec.get("mu", 0.2)))
    if law == "pv":
        return PVFriction(**{k: float(spec[k]) for k in ("a1", "b1", "a2", "b2") if k in spec})
    raise ValueError(f"friction.law = {law!r}; expected 'constant' or 'pv'")


def load_loads(folder, sound_speed_m_s=340.3):
    """Loads from thrust.csv, mass.csv and aero.csv in a case folder."""
    folder = Path(folder)
    thrust = validate.read_csv_columns(folder / "thrust.csv", ("t_s", "thrust_N"))
    mass = validate.read_csv_columns(folder / "mass.csv", ("t_s", "mass_kg", "pitch_inertia_kg_m2"))
    aero = validate.read_csv_columns(folder / "aero.csv", ("mach", "lift_N", "drag_N", "pitch_moment_N_m"))
    return Loads.from_tables(thrust["t_s"], thrust["thrust_N"], mass["t_s"], mass["mass_kg"],
                             mass["pitch_inertia_kg_m2"], aero["mach"], aero["lift_N"], aero["drag_N"],
                             aero["pitch_moment_N_m"], sound_speed_m_s)


def load_case(name_or_folder="dang2022", seed=None, track=None):
    """Load a case folder (built-in name or path). The track is synthesised from case.json's spectrum
    with `seed` (default: the file's seed) unless a TrackProfile is passed as `track`."""
    folder = DATA_DIR / name_or_folder if (DATA_DIR / str(name_or_folder)).is_dir() else Path(name_or_folder)
    if not (folder / "case.json").is_file():
        raise FileNotFoundError(f"case folder {folder}: no case.json; expected a built-in name {builtin_cases()} or a folder")
    spec = json.loads((folder / "case.json").read_text())
    for key, sub in (("slippers", ("xi_m", "eta_m", "gap_m", "stiffness_N_per_m_e", "exponent", "damping_N_s_per_m",
                                   "dmax_m", "area_m2")), ("track", ("length_m", "ds_m")), ("friction", ()),
                     ("t_end_s", ())):
        if key not in spec or any(k not in spec[key] for k in sub):
            missing = [key] if key not in spec else [f"{key}.{k}" for k in sub if k not in spec[key]]
            raise ValueError(f"{folder / 'case.json'}: missing {missing}; see jaxsled/data/dang2022/case.json")
    sl = spec["slippers"]
    slippers = Slippers.from_arrays(sl["xi_m"], sl["eta_m"], sl["gap_m"], sl["stiffness_N_per_m_e"],
                                    sl["exponent"], sl["damping_N_s_per_m"], sl["dmax_m"], sl["area_m2"])
    tr = spec["track"]
    spectrum = TrackSpectrum(**{k: v for k, v in tr.items() if k not in ("length_m", "ds_m", "seed", "x0_m")})
    if track is None:
        s = tr.get("seed", 0) if seed is None else seed
        batched = synthesize(spectrum, tr["length_m"], tr["ds_m"], [s], x0_m=tr.get("x0_m", 0.0))
        track = jax.tree.map(lambda a: a[0], batched)
    loads = load_loads(folder, spec.get("sound_speed_m_s", 340.3))
    return Case(slippers=slippers, loads=loads, track=track, friction=_friction_from(spec["friction"]),
                friction_v_reg_m_s=float(spec.get("friction_v_reg_m_s", 0.01)), t_end_s=float(spec["t_end_s"]),
                spectrum=spectrum)


def builtin_cases():
    return sorted(p.name for p in DATA_DIR.iterdir() if (p / "case.json").is_file())
