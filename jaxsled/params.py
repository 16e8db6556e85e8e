"""Parameter paths into a Case: the one place that reads and replaces a case's values by name.

A path names a leaf of the Case pytree by attributes, optionally followed by a NumPy index:
``"slippers.stiffness"``, ``"slippers.gap_m[0]"`` (the front slipper's gap),
``"loads.aero_table.ys[:, 0]"`` (the lift column), ``"track_spectrum.scales[2]"``. `apply`
replaces the named parts of a case by values (broadcast over the indexed part), traceably, so
one compiled function can vmap over many parameter points. A `Parameter` adds bounds and a scale
(linear or logarithmic) and may be `relative`, a factor on the case's own values (e.g. "lift
x0.3-x6 of the table").
"""

from __future__ import annotations

import math
import re

import equinox as eqx
import jax.numpy as jnp
import numpy as np

_PATH = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)(\[[0-9:, \-]*\])?$")


def parse(path):
    """(attribute names, index or None) of a path such as 'loads.aero_table.ys[:, 0]'."""
    m = _PATH.match(str(path).strip())
    if not m:
        raise ValueError(f"parameter path {path!r}: expected attribute names joined by '.', optionally followed "
                         "by an index, e.g. 'slippers.gap_m[0]' or 'loads.aero_table.ys[:, 0]'")
    names = tuple(m.group(1).split("."))
    if m.group(2) is None:
        return names, None
    parts = []
    for p in m.group(2)[1:-1].split(","):
        p = p.strip()
        if p == ":":
            parts.append(slice(None))
        elif re.fullmatch(r"-?[0-9]+", p):
            parts.append(int(p))
        else:
            raise ValueError(f"parameter path {path!r}: index part {p!r}; expected an integer or ':'")
    return names, tuple(parts)


def _leaf(case, names, path):
    obj = case
    for i, n in enumerate(names):
        if obj is None:
            raise ValueError(f"parameter path {path!r}: {'.'.join(names[:i])} is None (not enabled in this case)")
        if not hasattr(obj, n):
            where = ".".join(names[:i]) or "the case"
            options = sorted(k for k in getattr(obj, "__dataclass_fields__", {}) if not k.startswith("_"))
            raise ValueError(f"parameter path {path!r}: {where} has no field {n!r}; expected one of {options}")
        obj = getattr(obj, n)
    if obj is None:
        raise ValueError(f"parameter path {path!r}: that part of the case is None (not enabled in this case)")
    return obj


def get(case, path):
    """The value(s) at `path` in `case` (an array; traceable)."""
    names, index = parse(path)
    leaf = jnp.asarray(_leaf(case, names, path))
    try:
        return leaf if index is None else leaf[index]
    except (IndexError, TypeError) as err:
        raise ValueError(f"parameter path {path!r}: index out of range for shape {leaf.shape}") from err


def check_paths(case, paths):
    """Raise ValueError for a path that does not name an array part of `case`; returns the paths."""
    for p in paths:
        v = get(case, p)
        if not np.issubdtype(np.asarray(v).dtype, np.floating):
            raise ValueError(f"parameter path {p!r}: names a {np.asarray(v).dtype} value; expected a float array")
    return tuple(paths)


def apply(case, values):
    """The case with each path of `values` {path: value} replaced (value broadcast over the indexed part).

    Traceable: values may be JAX tracers. Paths to the same leaf are applied in order."""
    for path, value in values.items():
        names, index = parse(path)

        def where(c, names=names):
            obj = c
            for n in names:
                obj = getattr(obj, n)
            return obj

        leaf = jnp.asarray(_leaf(case, names, path))
        v = jnp.asarray(value, dtype=leaf.dtype)
        new = jnp.broadcast_to(v, leaf.shape) if index is None else leaf.at[index].set(
            jnp.broadcast_to(v, leaf[index].shape))
        case = eqx.tree_at(where, case, new)
    return case


class Parameter(eqx.Module):
    """One unknown: a path into the case, SI bounds [lower, upper], a log scale, and `relative`.

    relative: the value is a factor on the case's own values at the path (bounds are factors).
    The search works in unit coordinates u in [0, 1] (`to_value`, `to_unit`)."""

    path: str = eqx.field(static=True)
    lower: float = eqx.field(static=True)
    upper: float = eqx.field(static=True)
    log: bool = eqx.field(static=True, default=False)
    relative: bool = eqx.field(static=True, default=False)

    def __check_init__(self):
        parse(self.path)
        a, b = self.lower, self.upper
        if not (math.isfinite(a) and math.isfinite(b) and a < b):
            raise ValueError(f"Parameter {self.path!r}: bounds ({a}, {b}); expected finite lower < upper")
        if (self.log or self.relative) and a <= 0:
            raise ValueError(f"Parameter {self.path!r}: lower bound {a} with a log scale or as a factor; expected > 0")

    def to_value(self, u):
        """The SI value (or factor) at unit coordinate u."""
        if self.log:
            return math.exp(math.log(self.lower) + u * (math.log(self.upper) - math.log(self.lower)))
        return self.lower + u * (self.upper - self.lower)

    def to_unit(self, value):
        """The unit coordinate of an SI value (or factor)."""
        if self.log:
            return (math.log(value) - math.log(self.lower)) / (math.log(self.upper) - math.log(self.lower))
        return (value - self.lower) / (self.upper - self.lower)


def apply_parameters(case, parameters, values, base=None):
    """The case with each Parameter set to its value (traceable); relative ones multiply `base`'s values
    (default: the case's own)."""
    base = case if base is None else base
    out = {}
    for p, v in zip(parameters, values):
        out[p.path] = jnp.asarray(get(base, p.path)) * v if p.relative else v
    return apply(case, out)


def parameter_from_dict(d, where="parameter"):
    """A Parameter from a JSON object {path, lower, upper, log?, relative?} (strict keys)."""
    known = {"path", "lower", "upper", "log", "relative", "why"}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; expected some of {sorted(known)}")
    for k in ("path", "lower", "upper"):
        if k not in d:
            raise ValueError(f"{where}: missing {k!r}")
    for k in ("lower", "upper"):
        if not isinstance(d[k], (int, float)) or isinstance(d[k], bool):
            raise ValueError(f"{where}.{k} = {d[k]!r}; expected a number")
    return Parameter(str(d["path"]), float(d["lower"]), float(d["upper"]), bool(d.get("log", False)),
                     bool(d.get("relative", False)))
