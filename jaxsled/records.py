"""Output records: one JSON writer (atomic, NaN as null) with a provenance block in every file.

`write_json(path, obj, provenance)` writes to a temporary file in the same folder, then renames
it, so a reader never sees a half-written file. `provenance(...)` says what made the numbers:
package version, git commit (if the package runs from a checkout), JAX and jaxlib versions,
devices, date, command line, the case's name and content hash, scheme and seeds.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import math
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np


def jsonable(obj):
    """JSON-ready copy: NumPy and JAX scalars and arrays to Python, NaN and infinities to None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "__array__") and not isinstance(obj, (str, bytes)):
        return jsonable(np.asarray(obj))
    return obj


def read_json(path, what):
    """Parsed JSON of a `what` file; ValueError naming the file for invalid JSON or an unreadable file."""
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: invalid JSON ({err})") from err
    except OSError as err:
        raise ValueError(f"{path}: cannot read the {what} file ({err.strerror})") from err


def atomic_write_bytes(path, data):
    """Write bytes to path through a temporary file in the same folder and a rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    tmp.replace(path)
    return path


def atomic_write_text(path, text):
    """Write text to path through a temporary file and a rename."""
    return atomic_write_bytes(path, text.encode())


def atomic_write_csv(path, rows, header, fmt="%.9g"):
    """Write a 2-D array as CSV with a header line (np.savetxt format), atomically."""
    import io

    buf = io.StringIO()
    np.savetxt(buf, np.asarray(rows), delimiter=",", header=header, comments="", fmt=fmt)
    return atomic_write_text(path, buf.getvalue())


def write_json(path, obj, provenance=None):
    """Write obj as JSON (atomic; NaN -> null); a provenance dict is stored under "provenance"."""
    data = dict(obj)
    if provenance is not None:
        data["provenance"] = provenance
    return atomic_write_text(path, json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n")


def case_hash(folder):
    """SHA-256 (first 16 hex digits) of a case folder's files (case.json and CSVs), in name order."""
    h = hashlib.sha256()
    for p in sorted(Path(folder).glob("*")):
        if p.is_file() and p.suffix in (".json", ".csv"):
            h.update(p.name.encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:16]


def _git_commit():
    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():
        return None
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def package_version():
    """The installed jaxsled version (None when the package runs uninstalled from a checkout)."""
    try:
        return metadata.version("jaxsled")
    except metadata.PackageNotFoundError:
        return None


def provenance(case_folder=None, case_name=None, scheme=None, seeds=None, **extra):
    """The provenance block of an output file (see the module docstring)."""
    import jax
    import jaxlib

    out = dict(package="jaxsled", version=package_version(), git_commit=_git_commit(), jax=jax.__version__,
               jaxlib=jaxlib.__version__, devices=[str(d) for d in jax.devices()],
               x64=bool(jax.config.jax_enable_x64),
               date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
               command=" ".join([Path(sys.argv[0]).name] + sys.argv[1:]), python=sys.version.split()[0])
    if case_folder is not None:
        out["case"] = dict(name=case_name or Path(case_folder).name, folder_name=Path(case_folder).name,
                           sha256_16=case_hash(case_folder))
    if scheme is not None:
        out["scheme"] = getattr(scheme, "name", str(scheme))
    for key, value in (("seeds", seeds), *extra.items()):
        if key.endswith("seeds") and value is not None:  # seeds, window_seeds, ...: compact when many
            s = np.unique(np.asarray(value, dtype=np.int64))
            contiguous = s.size > 8 and s[-1] - s[0] + 1 == s.size
            value = dict(first=int(s[0]), last=int(s[-1]), count=int(s.size)) if contiguous else s.tolist()
        if value is not None:
            out[key] = value
    return out
