import jax.numpy as jnp
import numpy as np
import pytest

from jaxsled.friction import ConstantFriction, PVFriction, friction_force


@pytest.mark.parametrize("pv", [0.0, 1e3, 2e4, 1e5])
def test_eq18_known_values(pv):
    mu = PVFriction().mu(pv / 100.0, 100.0)
    assert float(mu) == pytest.approx(0.1231 * np.exp(-3.889e-4 * pv) + 0.2994 * np.exp(-1.435e-5 * pv))


def test_eq18_limits():
    law = PVFriction()
    assert float(law.mu(0.0, 1000.0)) == pytest.approx(0.4225)
    assert float(law.mu(20.0, 1000.0)) == pytest.approx(0.2245, abs=2e-3)


def test_friction_opposes_sliding():
    assert friction_force(1e4, 100.0, 0.2, 0.01) == pytest.approx(-2e3)
    assert friction_force(-1e4, 100.0, 0.2, 0.01) == pytest.approx(-2e3)
    assert friction_force(1e4, -5.0, 0.2, 0.01) == pytest.approx(2e3)
    assert float(ConstantFriction(0.2).mu(jnp.ones(3), 1.0)[1]) == 0.2
