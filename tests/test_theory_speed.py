"""The theory's caches and scalar fast paths give the same numbers, bit for bit, as the plain code."""
import numpy as np
import pytest
from granular import theory
from granular.theory import plate, solver

pytestmark = pytest.mark.unit

THETAS = np.concatenate([[0.0, 1e-300, 1e-17, 1e-6, 0.5, 0.75, 0.75 + 1e-16, 1.0, 1.25, 1.25 + 2e-16, 1.5, 40.0],
                         np.random.default_rng(1).uniform(0.0, 2.0, 200)])


def test_scalar_parts_and_integrals_match_the_array_path():
    A, B, h = theory._parts(THETAS)
    Fa, Ga = theory.F(THETAS, 0.9), theory.G(THETAS)
    for i, th in enumerate(THETAS):
        assert tuple(float(v) for v in theory._parts(th)) == (A[i], B[i], h[i])
        assert float(theory.F(th, 0.9)) == Fa[i] and float(theory.G(th)) == Ga[i]


def test_scalar_horner_matches_the_array_path():
    xs = np.random.default_rng(2).uniform(-0.25, 0.25, 100)
    for coef in (theory._AL, theory._HH, plate._TRI_SER):
        arr = theory._horner(coef, xs)
        assert all(float(theory._horner(coef, x)) == arr[i] for i, x in enumerate(xs))


def test_scalar_psi_triangle_matches_the_array_path():
    gm = np.concatenate([[1e-3, 0.5, 1.0, 1.0 - 1e-16, 3.999999, 4.0, 1e8], np.geomspace(0.05, 50.0, 200)])
    arr = plate.psi_triangle(gm)
    assert all(plate.psi_triangle(g) == arr[i] for i, g in enumerate(gm))
    with pytest.raises(ValueError):
        plate.psi_triangle(0.0)


def test_bad_theta_still_raises():
    for th in (-1e-300, np.inf, np.nan):
        with pytest.raises(ValueError):
            theory._parts(th)


def test_signature_stops_early_without_changing_sig():
    wf = plate.WAVEFORMS["sine"]
    rng = np.random.default_rng(3)
    c, th = np.geomspace(1e-3, 20.0, 2000), rng.uniform(0.0, 1.0, 2000)
    assert np.array_equal(plate._signature(wf, c, th), plate._trajectories(wf, c, th)[3])


def test_cached_paper_solve_is_the_uncached_one_and_a_copy():
    args = (50, 1.18e-3, 4.8e-2, 0.95, 0.95, "triangle", 1e-3, 30.0)
    fresh = solver._solve_paper_cached.__wrapped__(50.0, 1.18e-3, 4.8e-2, 0.95, 0.95, "triangle", 1e-3, 30.0,
                                                   theory.G_DEFAULT, "exact", "kinetic")
    r1 = theory.solve(*args, qin_model="kinetic")
    r1.T_z = -1.0                       # a caller's change must not reach the cache
    r2 = theory.solve(*args, qin_model="kinetic")
    assert r2.as_dict() == fresh.as_dict() and r2 is not r1
