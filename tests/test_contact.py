import jax
import jax.numpy as jnp
import pytest

from jaxsled import contact, dynamics, solve
from jaxsled.contact import ExactContact
from jaxsled.loads import G_M_S2

from .conftest import make_case

K, E, C, DMAX = 2e10, 1.5, 5e4, 1e-5


def test_step3_known_points():
    assert contact.step3(-1.0, 0.0, 0.0, 1.0, 5.0) == 0.0
    assert contact.step3(0.5, 0.0, 0.0, 1.0, 5.0) == pytest.approx(2.5)
    assert contact.step3(0.25, 0.0, 0.0, 1.0, 1.0) == pytest.approx(0.25**2 * (3 - 0.5))
    assert contact.step3(2.0, 0.0, 0.0, 1.0, 5.0) == 5.0


def test_step5_is_c2_at_ends():
    d2 = jax.grad(jax.grad(lambda x: contact.step5(x, 0.0, 0.0, 1.0, 1.0)))
    assert abs(float(d2(1e-6))) < 1e-4 and abs(float(d2(1 - 1e-6))) < 1e-4
    assert contact.step5(0.5, 0.0, 0.0, 1.0, 2.0) == pytest.approx(1.0)


def test_impact_known_points():
    d = 4e-6
    s = (d / DMAX) ** 2 * (3 - 2 * d / DMAX)
    assert contact.impact_force(d, 0.3, K, E, C, DMAX) == pytest.approx(K * d**1.5 + s * C * 0.3)
    assert contact.impact_force(5e-5, -0.1, K, E, C, DMAX) == pytest.approx(K * 5e-5**1.5 - C * 0.1)
    assert contact.impact_force(-1e-6, 5.0, K, E, C, DMAX) == 0.0
    # fast separation: the damping term would pull, the max() keeps the force >= 0
    assert contact.impact_force(1e-6, -100.0, K, E, C, DMAX) == 0.0


@pytest.mark.parametrize("d,v", [(3e-6, 0.5), (2e-5, -0.2), (-2e-6, 1.0), (5e-7, -3.0)])
def test_smooth_tends_to_exact(d, v):
    exact = float(contact.impact_force(d, v, K, E, C, DMAX))
    errs = [abs(float(contact.smooth_impact_force(d, v, K, E, C, DMAX, w)) - exact) for w in (1e-7, 1e-8, 1e-9)]
    scale = K * (1e-6) ** 1.5
    assert errs[-1] < 1e-2 * scale
    assert errs[2] <= errs[0]


def test_two_sided_signs():
    law = ExactContact()
    up = contact.two_sided_force(law, -1e-5, 0.0, 1.9e-3, K, E, C, DMAX)
    down = contact.two_sided_force(law, 1.9e-3 + 1e-5, 0.0, 1.9e-3, K, E, C, DMAX)
    free = contact.two_sided_force(law, 1e-3, 0.3, 1.9e-3, K, E, C, DMAX)
    assert up > 0 and down < 0 and free == 0.0
    assert up == pytest.approx(-down)


def _drop(case, v0, t1=3e-3, dt=1e-7):
    """Drop the sled (no pitch) at v0 [m/s] onto a flat rail with gravity off; return the rebound speed."""
    case = eqx_tree_gravity(case)
    y0 = jnp.array([0.0, 0.0, 1e-6, -v0, 0.0, 0.0, 0.0])
    ts, ys, res, n = solve.solve(case, y0, 0.0, t1, solve.rk4(dt), solve.SaveEnd(), 40000)
    return float(ys[-1, dynamics.VY])


def eqx_tree_gravity(case):
    import equinox as eqx

    return eqx.tree_at(lambda c: c.gravity_m_s2, case, 0.0)


def test_restitution_lankarani_nikravesh_relation():
    """With damping c(d) = chi K d^e (chi from L-N for e_r), a single impact rebounds at about e_r v0."""
    v0, e_r = 0.5, 0.9
    chi = contact.ln_damping_from_restitution(K, E, e_r, v0)

    from jaxsled.contact import AbstractContact

    class LNContact(AbstractContact):  # a user's own law: subclass the abstract base
        def force(self, d, d_dot, K, e, c, dmax):
            dp = jnp.where(d > 0, d, 0.0)
            return jnp.where(d > 0, jnp.maximum(K * dp**e * (1 + chi * d_dot), 0.0), 0.0)

    case = make_case(contact=LNContact(), xi_m=(0.0,), eta_m=0.0, mass_kg=300.0)
    v1 = _drop(case, v0)
    assert v1 / v0 == pytest.approx(e_r, abs=0.02)


def test_impact_restitution_undamped_and_damped():
    elastic = _drop(make_case(c=0.0, xi_m=(0.0,), eta_m=0.0, mass_kg=300.0), 0.5)
    damped = _drop(make_case(c=5e4, xi_m=(0.0,), eta_m=0.0, mass_kg=300.0), 0.5)
    more = _drop(make_case(c=2e5, xi_m=(0.0,), eta_m=0.0, mass_kg=300.0), 0.5)
    assert elastic / 0.5 == pytest.approx(1.0, abs=1e-4)
    assert 0.0 < more < damped < elastic


def test_static_sag():
    """At rest on a flat rail the slippers sink by (m g / N / K)^(1/e)."""
    m = 600.0
    case = make_case(mass_kg=m, c=3e5)
    y0 = jnp.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    ts, ys, res, n = solve.solve(case, y0, 0.0, 0.3, solve.rk4(1e-5), solve.SaveEnd(), 40000)
    expected = contact.static_sag(m * G_M_S2 / 3, K, E)
    assert -float(ys[-1, dynamics.Y]) == pytest.approx(expected, rel=1e-3)
    assert abs(float(ys[-1, dynamics.VY])) < 1e-6


def test_contact_laws_are_checked(release_case):
    import dataclasses

    import pytest

    from jaxsled.contact import AbstractContact, SmoothContact

    with pytest.raises(TypeError):
        AbstractContact()  # abstract: force is not defined
    with pytest.raises(ValueError, match="SmoothContact.width_m = -1"):
        SmoothContact(width_m=-1.0)
    with pytest.raises(TypeError, match="contact = 'exact'; expected a contact law"):
        dataclasses.replace(release_case, contact="exact")
