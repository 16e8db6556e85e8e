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

from . import params, records, validate
from .runtime import require_float64
from .contact import AbstractContact, ExactContact
from .friction import AbstractFriction, ConstantFriction, PVFriction
from .loads import G_M_S2, AeroFluctuation, Loads, Table
from .track import BandSpectrum, TrackProfile, TrackSpectrum, check_seeds, synthesize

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


class SlipperMount(eqx.Module):
    """Compliant slippers (a model option, off by default: slippers rigid on the body, as in the paper).

    Each slipper is a mass mass_kg [kg] on a spring-damper mount (stiffness_N_per_m [N/m],
    damping_N_s_per_m [N s/m]) to its body point, moving vertically only; the rail contact acts on
    the slipper and the mount force on the body. The state then carries each slipper's deflection
    above its body point [m] and its rate [m/s] (`dynamics.state_size`). The body keeps the case's
    mass less the slippers'. accelerometer: "slipper" (on the slipper mass, default) or "body" (on
    the body at the front slipper's point). Values are shared by all slippers and traceable.
    """

    mass_kg: float
    stiffness_N_per_m: float
    damping_N_s_per_m: float
    accelerometer: str = eqx.field(static=True, default="slipper")

    def __check_init__(self):
        if self.accelerometer not in ("slipper", "body"):
            raise ValueError(f"SlipperMount.accelerometer = {self.accelerometer!r}; expected 'slipper' or 'body'")
        validate.concrete_fields(self, positive=("mass_kg", "stiffness_N_per_m"), nonnegative=("damping_N_s_per_m",))

    @property
    def frequency_hz(self):
        """Natural frequency [Hz] of the slipper on its mount, sqrt(k / m) / 2 pi."""
        return float(np.sqrt(self.stiffness_N_per_m / self.mass_kg) / (2 * np.pi))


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

    contact: a contact law (contact.AbstractContact: ExactContact (Eq. 7), SmoothContact(width_m)); friction: a friction law;
    friction_v_reg_m_s: sliding speed [m/s] over which the friction sign is regularised (tanh);
    t_end_s: end of the powered run [s] (the paper's t_total).
    """

    slippers: Slippers
    loads: Loads
    track: TrackProfile
    friction: AbstractFriction = ConstantFriction(0.2)
    contact: AbstractContact = ExactContact()
    wear: WearProfile = eqx.field(default_factory=WearProfile.none)
    gravity_m_s2: float = G_M_S2
    friction_v_reg_m_s: float = 0.01
    t_end_s: float = 9.475
    spectrum: TrackSpectrum | BandSpectrum | None = None
    aero_fluctuation: AeroFluctuation | None = None
    mount: SlipperMount | None = None
    name: str = eqx.field(static=True, default="case")

    def __check_init__(self):
        require_float64(f"case {self.name!r}")
        validate.concrete_fields(self, positive=("friction_v_reg_m_s", "t_end_s", "gravity_m_s2"))
        if not isinstance(self.contact, AbstractContact):
            raise TypeError(f"case {self.name!r}: contact = {self.contact!r}; expected a contact law, an instance of "
                            "jaxsled.contact.AbstractContact (ExactContact(), SmoothContact(width_m))")
        ys = self.loads.mass_properties.ys
        if self.mount is not None and isinstance(self.mount.mass_kg, (int, float)) and not isinstance(
                ys, jax.core.Tracer):
            m_min = float(np.min(np.asarray(ys)[:, 0]))
            if self.mount.mass_kg * self.slippers.count >= 0.5 * m_min:
                raise ValueError(f"case {self.name!r}: mount.mass_kg = {self.mount.mass_kg} for "
                                 f"{self.slippers.count} slippers; expected the slippers below half the sled's "
                                 f"smallest mass {m_min:.1f} kg")

    def with_gap(self, gap_m):
        """The same case with every slipper's gap set to gap_m [m] (scalar or one per slipper; traceable).

        Concrete values are checked: finite, 0.05-20 mm (outside, likely mm or um given as metres),
        and one value or one per slipper."""
        if not isinstance(gap_m, jax.core.Tracer):
            g = validate.gap_m("with_gap: gap_m", gap_m)
            if g.ndim > 1 or g.size not in (1, self.slippers.count):
                raise ValueError(f"with_gap: gap_m of shape {g.shape}; expected one gap or one per slipper "
                                 f"({self.slippers.count})")
        return params.apply(self, {"slippers.gap_m": gap_m})


CASE_KEYS = {  # key: (required, type) of case.json; nested objects are checked by their own readers
    "name": (False, str), "description": (False, str), "t_end_s": (True, float), "sound_speed_m_s": (False, float),
    "friction_v_reg_m_s": (False, float), "friction": (True, dict), "slippers": (True, dict), "track": (True, dict),
    "aero_fluctuation": (False, dict), "mount": (False, dict), "provenance": (False, str),
}
SLIPPER_KEYS = ("xi_m", "eta_m", "gap_m", "stiffness_N_per_m_e", "exponent", "damping_N_s_per_m", "dmax_m", "area_m2")
TRACK_GRID_KEYS = ("length_m", "ds_m", "seed", "x0_m")
SPECTRUM_KEYS = ("family", "scale", "wavelength_min_m", "wavelength_max_m", "short_band_psd_m2_per_rad_m",
                 "short_band_min_m", "short_band_max_m")
BAND_KEYS = ("family", "edges_m", "scales")
FRICTION_KEYS = {"constant": ("law", "mu"), "pv": ("law", "a1", "b1", "a2", "b2")}
AERO_FLUCTUATION_KEYS = ("area_m2", "xi_m", "wavelength_m", "octaves", "air_density_kg_m3")
MOUNT_KEYS = ("mass_kg", "stiffness_N_per_m", "damping_N_s_per_m", "accelerometer")


def _number(where, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{where} = {v!r}; expected a number")
    return float(v)


def _numbers(where, v):
    vals = v if isinstance(v, list) else [v]
    return [_number(f"{where}[{i}]" if isinstance(v, list) else where, x) for i, x in enumerate(vals)]


def _friction_from(spec, where="friction"):
    law = spec.get("law", "constant") if isinstance(spec, dict) else None
    if law not in FRICTION_KEYS:
        raise ValueError(f"{where}.law = {law!r}; expected 'constant' or 'pv'")
    validate.check_keys(where, spec, FRICTION_KEYS[law], required=("mu",) if law == "constant" else ())
    if law == "constant":
        return ConstantFriction(_number(f"{where}.mu", spec["mu"]))
    return PVFriction(**{k: _number(f"{where}.{k}", spec[k]) for k in ("a1", "b1", "a2", "b2") if k in spec})


def spectrum_from_dict(tr, where="track"):
    """A TrackSpectrum, or a BandSpectrum when the object has `edges_m`, from case.json's track object."""
    body = {k: v for k, v in tr.items() if k not in TRACK_GRID_KEYS}
    if "edges_m" in body:
        validate.check_keys(where, body, BAND_KEYS, required=("edges_m", "scales"))
        return BandSpectrum(body.get("family", "german_low"), tuple(_numbers(f"{where}.edges_m", body["edges_m"])),
                            _numbers(f"{where}.scales", body["scales"]))
    validate.check_keys(where, body, SPECTRUM_KEYS)
    return TrackSpectrum(**{k: (v if k == "family" else _number(f"{where}.{k}", v)) for k, v in body.items()})


def spectrum_to_dict(spectrum):
    """The JSON object of a TrackSpectrum or BandSpectrum (inverse of `spectrum_from_dict`)."""
    if isinstance(spectrum, BandSpectrum):
        return dict(family=spectrum.family, edges_m=list(spectrum.edges_m),
                    scales=[float(x) for x in np.asarray(spectrum.scales)])
    return {k: (getattr(spectrum, k) if k == "family" else float(getattr(spectrum, k))) for k in SPECTRUM_KEYS}


def load_loads(folder, sound_speed_m_s=340.3):
    """Loads from thrust.csv, mass.csv and aero.csv in a case folder."""
    folder = Path(folder)
    thrust = validate.read_csv_columns(folder / "thrust.csv", ("t_s", "thrust_N"))
    mass = validate.read_csv_columns(folder / "mass.csv", ("t_s", "mass_kg", "pitch_inertia_kg_m2"))
    aero = validate.read_csv_columns(folder / "aero.csv", ("mach", "lift_N", "drag_N", "pitch_moment_N_m"))
    return Loads.from_tables(thrust["t_s"], thrust["thrust_N"], mass["t_s"], mass["mass_kg"],
                             mass["pitch_inertia_kg_m2"], aero["mach"], aero["lift_N"], aero["drag_N"],
                             aero["pitch_moment_N_m"], sound_speed_m_s)


def case_folder(name_or_folder):
    """The folder of a built-in case name or a path; FileNotFoundError when it has no case.json."""
    folder = DATA_DIR / name_or_folder if (DATA_DIR / str(name_or_folder)).is_dir() else Path(name_or_folder)
    if not (folder / "case.json").is_file():
        raise FileNotFoundError(f"case folder {folder}: no case.json; expected a built-in name {builtin_cases()} "
                                "or a folder")
    return folder


def read_spec(folder):
    """case.json of a case folder, parsed, with the file named in any JSON error."""
    return records.read_json(Path(folder) / "case.json", "case")


def file_track_seed(folder):
    """The track seed of case.json (0 where it names none): the rail of `load_case(folder)` without a seed."""
    return int(read_spec(folder)["track"].get("seed", 0))


def load_case(name_or_folder="dang2022", seed=None, track=None):
    """Load a case folder (built-in name or path). The track is synthesised from case.json's spectrum
    with `seed` (default: the file's seed) unless a TrackProfile is passed as `track`.

    case.json is read strictly: unknown keys are errors (with a did-you-mean), so are missing
    required keys and strings where numbers belong; every error names the file and the field."""
    require_float64(f"load_case({str(name_or_folder)!r})")
    if seed is not None:
        check_seeds([seed], "load_case: seed")
    folder = case_folder(name_or_folder)
    path = folder / "case.json"
    spec = read_spec(folder)
    try:
        validate.check_keys(str(path), spec, CASE_KEYS, required=[k for k, (req, _) in CASE_KEYS.items() if req])
        for k, (_, typ) in CASE_KEYS.items():
            if k in spec and typ is float:
                _number(f"{path}: {k}", spec[k])
            elif k in spec and not isinstance(spec[k], typ):
                raise ValueError(f"{path}: {k} = {spec[k]!r}; expected a {typ.__name__}")
        sl = spec["slippers"]
        validate.check_keys(f"{path}: slippers", sl, SLIPPER_KEYS, required=SLIPPER_KEYS)
        vals = {k: _numbers(f"{path}: slippers.{k}", sl[k]) for k in SLIPPER_KEYS}
        slippers = Slippers.from_arrays(*(vals[k] for k in SLIPPER_KEYS))
        tr = spec["track"]
        validate.check_keys(f"{path}: track", tr, TRACK_GRID_KEYS + SPECTRUM_KEYS + BAND_KEYS,
                            required=("length_m", "ds_m"))
        spectrum = spectrum_from_dict(tr, f"{path}: track")
        fl = spec.get("aero_fluctuation")
        fluct = None
        if fl is not None:
            validate.check_keys(f"{path}: aero_fluctuation", fl, AERO_FLUCTUATION_KEYS,
                                required=("area_m2", "xi_m", "wavelength_m"))
            fluct = AeroFluctuation(**{k: _number(f"{path}: aero_fluctuation.{k}", v) for k, v in fl.items()})
        mt = spec.get("mount")
        mount = None
        if mt is not None:
            validate.check_keys(f"{path}: mount", mt, MOUNT_KEYS, required=MOUNT_KEYS[:3])
            mount = SlipperMount(**{k: (v if k == "accelerometer" else _number(f"{path}: mount.{k}", v))
                                    for k, v in mt.items()})
        friction = _friction_from(spec["friction"], f"{path}: friction")
        if track is None:
            s = tr.get("seed", 0) if seed is None else seed
            grid = {k: _number(f"{path}: track.{k}", tr[k]) for k in ("length_m", "ds_m")}
            x0 = _number(f"{path}: track.x0_m", tr.get("x0_m", 0.0))
            batched = synthesize(spectrum, grid["length_m"], grid["ds_m"], [s], x0_m=x0)
            if fluct is not None:
                batched = fluct.realise(batched, [s], grid["length_m"], grid["ds_m"], x0)
            track = jax.tree.map(lambda a: a[0], batched)
        elif fluct is not None and track.aero_n is None:
            raise ValueError(f"{path}: the case has an aero_fluctuation but the given track has no aero process; "
                             "build it with AeroFluctuation.realise")
        loads = load_loads(folder, _number(f"{path}: sound_speed_m_s", spec.get("sound_speed_m_s", 340.3)))
        return Case(slippers=slippers, loads=loads, track=track, friction=friction,
                    friction_v_reg_m_s=float(spec.get("friction_v_reg_m_s", 0.01)), t_end_s=float(spec["t_end_s"]),
                    spectrum=spectrum, aero_fluctuation=fluct, mount=mount, name=str(spec.get("name", folder.name)))
    except ValueError as err:
        msg = str(err)
        raise ValueError(msg if str(path) in msg else f"{path}: {msg}") from None


def save_case(case, folder, template=None, description=None, provenance=None):
    """Write `case` as a case folder that `load_case` reads: case.json, thrust.csv, mass.csv, aero.csv,
    and the template's wear.json (the wear surrogate of its slipper, which the Case does not hold).

    template: a case folder whose case.json supplies the track grid (length, spacing, seed, x0) and
    keys this function does not derive (default: the built-in dang2022). Returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    template = case_folder("dang2022" if template is None else template)
    spec = read_spec(template)
    if (template / "wear.json").is_file():
        records.atomic_write_text(folder / "wear.json", (template / "wear.json").read_text())
    sl = case.slippers
    spec["name"] = case.name
    if description is not None:
        spec["description"] = description
    if provenance is not None:
        spec["provenance"] = provenance
    spec["slippers"] = {k: [float(v) for v in np.asarray(getattr(sl, f))] for k, f in zip(
        SLIPPER_KEYS, ("xi_m", "eta_m", "gap_m", "stiffness", "exponent", "damping", "dmax_m", "area_m2"))}
    fr = case.friction
    spec["friction"] = (dict(law="constant", mu=float(fr.value)) if isinstance(fr, ConstantFriction) else
                        dict(law="pv", **{k: float(getattr(fr, k)) for k in ("a1", "b1", "a2", "b2")}))
    grid = {k: spec["track"][k] for k in TRACK_GRID_KEYS if k in spec["track"]}
    spec["track"] = {**spectrum_to_dict(case.spectrum), **grid}
    spec.pop("aero_fluctuation", None)
    if case.aero_fluctuation is not None:
        fl = case.aero_fluctuation
        spec["aero_fluctuation"] = {k: float(getattr(fl, k)) for k in AERO_FLUCTUATION_KEYS}
    spec.pop("mount", None)
    if case.mount is not None:
        spec["mount"] = {k: (case.mount.accelerometer if k == "accelerometer" else float(getattr(case.mount, k)))
                         for k in MOUNT_KEYS}
    spec["t_end_s"] = float(case.t_end_s)
    spec["sound_speed_m_s"] = float(case.loads.sound_speed_m_s)
    spec["friction_v_reg_m_s"] = float(case.friction_v_reg_m_s)
    L = case.loads
    th = np.asarray(L.thrust.ys)
    mp = np.asarray(L.mass_properties.ys)
    ae = np.asarray(L.aero_table.ys)
    records.atomic_write_csv(folder / "thrust.csv", np.c_[np.asarray(L.thrust.x), th[:, 0]], "t_s,thrust_N")
    records.atomic_write_csv(folder / "mass.csv", np.c_[np.asarray(L.mass_properties.x), mp],
                             "t_s,mass_kg,pitch_inertia_kg_m2")
    records.atomic_write_csv(folder / "aero.csv", np.c_[np.asarray(L.aero_table.x), ae],
                             "mach,lift_N,drag_N,pitch_moment_N_m")
    records.atomic_write_text(folder / "case.json", json.dumps(spec, indent=2) + "\n")
    records.write_json(folder / "provenance.json", dict(written_by="jaxsled.case.save_case",
                                                        template=template.name),
                       records.provenance(folder, case.name))  # what wrote the folder; load_case reads case.json
    return folder


def builtin_cases():
    return sorted(p.name for p in DATA_DIR.iterdir() if (p / "case.json").is_file())
