"""jaxsled: a differentiable JAX simulator of a hypersonic monorail rocket sled on a rough rail.

Importing jaxsled turns on float64 in JAX (penetrations are micrometres at positions of km).
"""

import jax

jax.config.update("jax_enable_x64", True)

from .case import Case, Slippers, WearProfile, builtin_cases, load_case  # noqa: E402
from .contact import ExactContact, SmoothContact  # noqa: E402
from .friction import ConstantFriction, PVFriction  # noqa: E402
from .solve import SimulationError, simulate  # noqa: E402
from .track import TrackProfile, TrackSpectrum  # noqa: E402

__all__ = ["Case", "Slippers", "WearProfile", "builtin_cases", "load_case", "ExactContact", "SmoothContact",
           "ConstantFriction", "PVFriction", "SimulationError", "simulate", "TrackProfile", "TrackSpectrum"]
