"""The theory's caches and scalar fast paths give the same numbers, bit for bit, as the plain code;
the plate model's fast breakpoint search and Newton loops the same flux integrals as the plain
bisection and masked loops they replace (kept here as the reference)."""
import numpy as np
import pytest
from scipy import special

from granular import theory
from granular.theory import plate, solver

THETAS = np.concatenate([[0.0, 1e-300, 1e-17, 1e-6, 0.5, 0.75, 0.75 + 1e-16, 1.0, 1.25, 1.25 + 2e-16, 1.5, 40.0],
                         np.random.default_rng(1).uniform(0.0, 2.0, 200)])


@pytest.mark.unit
def test_scalar_parts_and_integrals_match_the_array_path():
    A, B, h = theory._parts(THETAS)
    Fa, Ga = theory.F(THETAS, 0.9), theory.G(THETAS)
    for i, th in enumerate(THETAS):
        assert tuple(float(v) for v in theory._parts(th)) == (A[i], B[i], h[i])
        assert float(theory.F(th, 0.9)) == Fa[i] and float(theory.G(th)) == Ga[i]


@pytest.mark.unit
def test_scalar_horner_matches_the_array_path():
    xs = np.random.default_rng(2).uniform(-0.25, 0.25, 100)
    for coef in (theory._AL, theory._HH, plate._TRI_SER):
        arr = theory._horner(coef, xs)
        assert all(float(theory._horner(coef, x)) == arr[i] for i, x in enumerate(xs))


@pytest.mark.unit
def test_scalar_psi_triangle_matches_the_array_path():
    gm = np.concatenate([[1e-3, 0.5, 1.0, 1.0 - 1e-16, 3.999999, 4.0, 1e8], np.geomspace(0.05, 50.0, 200)])
    arr = plate.psi_triangle(gm)
    assert all(plate.psi_triangle(g) == arr[i] for i, g in enumerate(gm))
    with pytest.raises(ValueError):
        plate.psi_triangle(0.0)


@pytest.mark.unit
def test_bad_theta_still_raises():
    for th in (-1e-300, np.inf, np.nan):
        with pytest.raises(ValueError):
            theory._parts(th)


@pytest.mark.unit
def test_signature_stops_early_without_changing_sig():
    wf = plate.WAVEFORMS["sine"]
    rng = np.random.default_rng(3)
    c, th = np.geomspace(1e-3, 20.0, 2000), rng.uniform(0.0, 1.0, 2000)
    assert np.array_equal(plate._signature(wf, c, th), plate._trajectories(wf, c, th)[3])


@pytest.mark.unit
def test_cached_paper_solve_is_the_uncached_one_and_a_copy():
    args = (50, 1.18e-3, 4.8e-2, 0.95, 0.95, "triangle", 1e-3, 30.0)
    fresh = solver._solve_paper_cached.__wrapped__(50.0, 1.18e-3, 4.8e-2, 0.95, 0.95, "triangle", 1e-3, 30.0,
                                                   theory.G_DEFAULT, "exact", "kinetic")
    r1 = theory.solve(*args, qin_model="kinetic")
    r1.T_z = -1.0                       # a caller's change must not reach the cache
    r2 = theory.solve(*args, qin_model="kinetic")
    assert r2.as_dict() == fresh.as_dict() and r2 is not r1


# ----------------------------------------------------------------------------- the plate model: reference code
# plate_flux_integrals as it was before the breakpoint search was vectorised (plain bisection, 64
# rounds x 56 steps) and the Newton loop compressed (masked over all entries), with the sine's
# six-candidate crit; everything else (waveforms, grid, quadrature) is the module's own
def _ref_crit(wf, t0, w):
    if wf.name != "sine":
        return wf.crit(t0, w)
    t0 = np.asarray(t0, dtype=float)
    w = np.broadcast_to(np.asarray(w, dtype=float), t0.shape)
    r = w / (2 * np.pi)
    inside = np.abs(r) < 1
    ph = np.arccos(np.clip(r, -1, 1)) / (2 * np.pi)
    k = np.floor(t0)[:, None] + np.array([0.0, 1.0, 2.0])[None, :]
    cand = np.concatenate([k + ph[:, None], k - ph[:, None]], axis=1)
    ok = inside[:, None] & (cand > t0[:, None]) & (cand < t0[:, None] + 1.0)
    return np.where(ok, cand, np.nan)


def _ref_next_hit(wf, ts, zs, w):
    cr = _ref_crit(wf, ts, w)
    pts = np.sort(np.concatenate([cr, (ts + 1.0)[:, None]], axis=1), axis=1)
    d = zs[:, None] + w[:, None] * (pts - ts[:, None]) - wf.z(pts)
    neg = (d <= 0) & np.isfinite(pts)
    neg[:, 0] &= ~(pts[:, 0] < ts + 1.0)
    has = neg.any(axis=1)
    j = np.argmax(neg, axis=1)
    n = len(ts)
    hi = pts[np.arange(n), j]
    lo = np.where(j > 0, pts[np.arange(n), np.maximum(j - 1, 0)], ts)
    hi, lo = np.where(has, hi, ts + 1.0), np.where(has, lo, ts)
    x = hi.copy()
    dx = zs + w * (x - ts) - wf.z(x)
    live = has & (hi - lo > 0) & (dx != 0)
    for _ in range(200):
        if not live.any():
            break
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = x - dx / np.where(live, w - wf.v(x), 1.0)
        xn = np.where((xn > lo) & (xn < hi) & np.isfinite(xn), xn, 0.5 * (lo + hi))
        dn = zs + w * (xn - ts) - wf.z(xn)
        pos = dn > 0
        lo = np.where(live & pos, xn, lo)
        hi = np.where(live & ~pos, xn, hi)
        x, dx = np.where(live, xn, x), np.where(live, dn, dx)
        live &= (hi - lo > 4e-16 * (1.0 + np.abs(hi))) & (np.abs(dx) > 1e-15 * (1.0 + np.abs(w)))
    return np.where(has, x, np.nan)


def _ref_trajectories(wf, c, th, max_hits=plate._MAX_HITS):
    sh = plate._SIG_HITS
    th = np.asarray(th, dtype=float).ravel()
    c = np.broadcast_to(np.asarray(c, dtype=float), th.shape).ravel()
    n = th.size
    zh, vh = wf.z(th), wf.v(th)
    weight = vh + c
    valid = weight > 0
    cb = _ref_crit(wf, th - 1.0, -c)
    db = zh[:, None] + c[:, None] * (th[:, None] - cb) - wf.z(cb)
    valid &= ~np.any(np.isfinite(cb) & (db <= 0) & (cb < th[:, None]), axis=1)
    w = 2.0 * vh + c
    t, z = th.copy(), zh.copy()
    nh = np.ones(n, dtype=np.int64)
    sig = wf.seg(th).astype(np.int64)
    active = valid & (w < wf.U)
    for k in range(1, max_hits):
        if not active.any():
            break
        idx = np.nonzero(active)[0]
        tn = _ref_next_hit(wf, t[idx], z[idx], w[idx])
        hit = np.isfinite(tn)
        ih = idx[hit]
        t[ih] = tn[hit]
        z[ih] = wf.z(t[ih])
        w[ih] = 2.0 * wf.v(t[ih]) - w[ih]
        nh[ih] += 1
        if k < sh:
            sig[ih] += wf.seg(t[ih]) << k
        active[:] = False
        active[ih] = w[ih] < wf.U
    w = np.where(active, wf.U, w)
    sig = np.where(valid, np.minimum(nh, sh) * (1 << sh) + sig, -1)
    return valid, np.where(valid, weight, 0.0), 0.5 * (w * w - c * c), sig


def _ref_signature(wf, c, th):
    return _ref_trajectories(wf, c, th, max_hits=plate._SIG_HITS)[3]


def _ref_flux_integrals(c, waveform, M=256, order=24):
    """The old breakpoint bisection and trajectories; the phase grid and the quadrature, which the
    speed-up did not touch, are plate's own."""
    wf = plate.WAVEFORMS[waveform]
    cs = np.atleast_1d(np.asarray(c, dtype=float))
    nc = cs.size
    grid = plate._phase_grid(wf, M)
    ng = grid.size
    sig = _ref_signature(wf, np.repeat(cs, ng), np.tile(grid, nc)).reshape(nc, ng)
    ic, jc = np.nonzero(sig[:, :-1] != sig[:, 1:])
    lo, hi, cell_hi, right_sig = grid[jc], grid[jc + 1], grid[jc + 1], sig[ic, jc + 1]
    cc = cs[ic]
    br_c, br_t = [], []
    for _ in range(64):
        if not lo.size:
            break
        s_lo = _ref_signature(wf, cc, lo)
        for _ in range(56):
            mid = 0.5 * (lo + hi)
            same = _ref_signature(wf, cc, mid) == s_lo
            lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
        br_c.append(ic)
        br_t.append(hi)
        more = _ref_signature(wf, cc, hi) != right_sig
        lo, hi, cell_hi, right_sig, cc, ic = hi[more], cell_hi[more], cell_hi[more], right_sig[more], cc[more], ic[more]
    br_c = np.concatenate(br_c) if br_c else np.zeros(0, dtype=int)
    br_t = np.concatenate(br_t) if br_t else np.zeros(0)
    return plate._flux_quadrature(wf, cs, br_c, br_t, order, True, trajectories=_ref_trajectories)


def _assert_same_integrals(new, ref):
    for name, a, b in zip("IJPH", new, ref):
        err = np.abs(a - b)
        rel = float(np.max(err / np.maximum(np.abs(b), 1e-300)))
        assert np.all((err <= 1e-13 * np.abs(b)) | (err <= 1e-15)), (name, rel)


def _table_speeds():
    """The incoming speeds c of theory.plate._eta_table('sine') and corrections._sine_table()."""
    wf = plate.WAVEFORMS["sine"]
    xl = special.roots_legendre(10)[0]
    Y1, Ytop = min(1.0, wf.U / wf.u), 3.0 * wf.U / wf.u
    ys = [Y1 * (0.5 * (np.cos(np.pi * (np.arange(32) + 0.5) / 32) + 1.0)) ** 2]
    for lo, n in ((Y1, 40), (0.0, 48)):
        e = np.unique(np.concatenate([np.linspace(lo, Ytop, n + 1), [wf.U / wf.u, 2 * wf.U / wf.u]]))
        ys.append((e[:-1, None] + 0.5 * np.diff(e)[:, None] * (xl[None, :] + 1.0)).ravel())
    return [y * wf.u for y in ys[:2]], ys[2] * wf.u


@pytest.mark.unit
@pytest.mark.parametrize("waveform", ["sine", "triangle"])
def test_next_hit_matches_the_masked_newton_loop(waveform):
    wf = plate.WAVEFORMS[waveform]
    rng = np.random.default_rng(4)
    ts = rng.uniform(0.0, 3.0, 3000)
    ts[:200] = np.round(ts[:200] * 4) / 4          # at the special phases
    w = rng.uniform(-1.2, 1.2, 3000) * wf.U
    w[200:400] = wf.v(ts[200:400]) * (1 + 1e-9)   # grazing: slow Newton
    zs = wf.z(ts)
    assert np.array_equal(plate._next_hit(wf, ts, zs, w), _ref_next_hit(wf, ts, zs, w), equal_nan=True)
    c, th = np.geomspace(1e-3, 20.0, 2000), rng.uniform(0.0, 1.0, 2000)
    for a, b in zip(plate._trajectories(wf, c * wf.u, th), _ref_trajectories(wf, c * wf.u, th)):
        assert np.array_equal(a, b)


@pytest.mark.unit
@pytest.mark.parametrize("waveform", ["sine", "triangle"])
def test_flux_integrals_match_plain_bisection_at_a_few_speeds(waveform):
    wf = plate.WAVEFORMS[waveform]
    # at 0, 15, 46 (sine) and 50 (triangle) some grid cells hold several changes (islands)
    c = np.geomspace(1e-3, 10.0, 60)[[0, 15, 30, 46, 50, 57]] * wf.u
    _assert_same_integrals(plate.plate_flux_integrals(c, waveform, M=64, extra=True),
                           _ref_flux_integrals(c, waveform, M=64))


@pytest.mark.slow
@pytest.mark.parametrize("waveform", ["sine", "triangle"])
def test_flux_integrals_match_plain_bisection(waveform):
    """A spread of c and, for the sine, the speeds of both tables (their M = 128): I, J, P, H as the
    plain bisection gives them, to round-off."""
    wf = plate.WAVEFORMS[waveform]
    c = np.geomspace(1e-3, 10.0, 200) * wf.u
    _assert_same_integrals(plate.plate_flux_integrals(c, waveform, extra=True), _ref_flux_integrals(c, waveform))
    if waveform == "sine":
        eta_c, sine_c = _table_speeds()
        for cc in (np.concatenate(eta_c), sine_c):
            _assert_same_integrals(plate.plate_flux_integrals(cc, waveform, M=128, extra=True),
                                   _ref_flux_integrals(cc, waveform, M=128))
