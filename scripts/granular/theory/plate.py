"""The vibrating plate: u of eq. (13), gamma, psi(gamma) for the triangle (footnote [f3]) and the
sine, and the ballistic plate model (waveforms, re-hits, flux integrals) psi comes from.
Derivation: MODEL.md, "The paper's model as implemented"."""
from __future__ import annotations

import math
from fractions import Fraction
from functools import lru_cache

import numpy as np
from scipy import special

from ..params import ParameterError
from .common import DRIVES, PSI_MODELS, _horner, _mp


def plate_speed(drive, a, f):
    """u of eq. (13): pi sqrt(2) a f (sine), 4 a f (triangle)."""
    if drive == "sine":
        return math.pi * math.sqrt(2.0) * a * f
    if drive == "triangle":
        return 4.0 * a * f
    raise ParameterError("drive", f"unknown drive {drive!r}; choose one of {DRIVES}")


def gamma_of(T_z, u):
    """gamma = sqrt(2 T_z / u^2), eq. (13)."""
    return np.sqrt(2.0 * np.asarray(T_z, dtype=float)) / u


# =============================================================================== psi(gamma)
# ---- triangle: footnote [f3]
_ETA_TRI = {  # eta(y) on [k-1, k] as (p, q, r): p + q y + r y^2 (derived in MODEL.md)
    1: (0, 2, 2), 2: (-3, 8, -1), 3: (9, -2, 1)}


def _eta_moments_tri(n):
    """mu_k = int_0^3 eta(y) y^k dy (exact fractions), k = 0..n."""
    mus = []
    for k in range(n + 1):
        s = Fraction(0)
        for hi, (p, q, r) in _ETA_TRI.items():
            lo = hi - 1
            for coef, j in ((p, 0), (q, 1), (r, 2)):
                s += coef * Fraction(hi ** (k + j + 1) - lo ** (k + j + 1), k + j + 1)
        mus.append(s)
    return mus


def _tri_series_coefficients(n=40):
    """psi = sum_n c_n gamma^{-2n}: psi = e^{-9x^2} + (x^2/2) int_0^3 eta e^{-x^2 y^2} dy, x = 1/gamma."""
    mu = _eta_moments_tri(2 * n)
    cs = [Fraction(1)]
    for k in range(1, n + 1):
        cs.append(Fraction((-9) ** k, math.factorial(k))
                  + Fraction(1, 2) * (-1) ** (k - 1) * mu[2 * k - 2] / math.factorial(k - 1))
    return cs


_TRI_SER_FRAC = _tri_series_coefficients()
_TRI_SER = np.array([float(c) for c in _TRI_SER_FRAC])
GAMMA_SERIES_TRI = 4.0   # psi_triangle switches from [f3] to the 1/gamma^2 series here
_GAMMA_ERFC_TRI = 1.0    # below: the erfc-regrouped form of [f3] (the printed form cancels as gamma -> 0)


def _psi_tri_closed(gamma):
    """[f3] as printed (erf form) for gamma >= 1, regrouped with erfc for gamma < 1 (no cancellation)."""
    g = np.asarray(gamma, dtype=float)
    x = 1.0 / g
    e1, e4, e9 = np.exp(-x * x), np.exp(-4 * x * x), np.exp(-9 * x * x)
    head = 0.25 * (2 + 3 * e1 - 6 * e4 + 3 * e9)
    pre = math.sqrt(math.pi) / (8.0 * g)
    c1, c2, c3 = special.erfc(x), special.erfc(2 * x), special.erfc(3 * x)
    small = (6 * (c2 - c1) + 18 * (c2 - c3) + g * g * (2 - 3 * c1 + 2 * c2 - c3))
    big = (6 + 3 * g * g) * special.erf(x) - (24 + 2 * g * g) * special.erf(2 * x) + (18 + g * g) * special.erf(3 * x)
    return head + pre * np.where(g < _GAMMA_ERFC_TRI, small, big)


def _psi_tri_series(gamma):
    x2 = 1.0 / np.asarray(gamma, dtype=float) ** 2
    return _horner(_TRI_SER, x2)


def psi_triangle_minus_one(gamma):
    """psi_triangle - 1 with full relative accuracy for gamma >= GAMMA_SERIES_TRI (series), else psi - 1."""
    g = np.asarray(gamma, dtype=float)
    x2 = 1.0 / np.maximum(g, GAMMA_SERIES_TRI) ** 2
    out = np.where(g >= GAMMA_SERIES_TRI, x2 * _horner(_TRI_SER[1:], x2), psi_triangle(g) - 1.0)
    return out if out.ndim else float(out)


def psi_triangle(gamma):
    """psi(gamma) for triangular driving, footnote [f3]; series in 1/gamma^2 for gamma >= 4."""
    g = np.asarray(gamma, dtype=float)
    if g.ndim == 0:    # a scalar needs only its own branch
        if not g > 0:
            raise ValueError("gamma must be > 0")
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            return float(_psi_tri_series(g) if g >= GAMMA_SERIES_TRI else _psi_tri_closed(g))
    if np.any(~(g > 0)):
        raise ValueError("gamma must be > 0")
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        big = g >= GAMMA_SERIES_TRI
        out = np.where(big, _psi_tri_series(np.where(big, g, GAMMA_SERIES_TRI)),
                       _psi_tri_closed(np.where(big, 1.0, g)))
    return out if out.ndim else float(out)


def psi_triangle_mp(gamma, dps=60):
    """[f3] evaluated in mpmath at ``dps`` digits (reference)."""
    mp = _mp()
    with mp.workdps(dps):
        g = mp.mpf(gamma)
        x = 1 / g
        return (mp.mpf(1) / 4 * (2 + 3 * mp.exp(-x**2) - 6 * mp.exp(-4 * x**2) + 3 * mp.exp(-9 * x**2))
                + mp.sqrt(mp.pi) / (8 * g) * ((6 + 3 * g**2) * mp.erf(x) - (24 + 2 * g**2) * mp.erf(2 * x)
                                             + (18 + g**2) * mp.erf(3 * x)))


def psi_from_eta_tri_exact(gamma):
    """psi from the derived piecewise-quadratic eta via exact Gaussian moments (checks [f3] term by term)."""
    g = np.asarray(gamma, dtype=float)
    x = 1.0 / g
    sp = math.sqrt(math.pi)

    def m(j, lo, hi):  # int_lo^hi y^j e^{-x^2 y^2} dy
        if j == 0:
            return sp / (2 * x) * (special.erf(hi * x) - special.erf(lo * x))
        if j == 1:
            return (np.exp(-(lo * x) ** 2) - np.exp(-(hi * x) ** 2)) / (2 * x * x)
        return (lo * np.exp(-(lo * x) ** 2) - hi * np.exp(-(hi * x) ** 2)) / (2 * x * x) + m(0, lo, hi) / (2 * x * x)
    tot = np.exp(-9 * x * x) / (0.5 * x * x)  # tail 4y for y > 3
    for hi, (p, q, r) in _ETA_TRI.items():
        lo = hi - 1
        tot = tot + p * m(0, lo, hi) + q * m(1, lo, hi) + r * m(2, lo, hi)
    return 0.5 * x * x * tot


# ---- the ballistic plate model (generic waveform; time in periods, lengths in a, speeds in a f)
class _Waveform:
    name = ""
    u = 1.0        # the paper's u of eq. (13), in units of a f
    U = 1.0        # max |V_b|
    special = ()   # phases (in [0, 1)) where the plate motion is not smooth or turns

    def z(self, t):
        raise NotImplementedError

    def v(self, t):
        raise NotImplementedError

    def zv(self, t):
        """(z(t), v(t))."""
        return self.z(t), self.v(t)

    def seg(self, t):
        """Label of the smooth piece of the motion at time t (kinks separate pieces)."""
        return np.zeros(np.shape(t), dtype=np.int64)

    def crit(self, t0, w):
        """(n, k) times in (t0, t0 + 1), nan-padded, where the line of slope w can touch the plate
        tangentially or the plate has a kink: between them line - plate is monotone."""
        raise NotImplementedError


class _Triangle(_Waveform):
    name, u, U, special = "triangle", 4.0, 4.0, (0.0, 0.5)

    def z(self, t):
        tau = np.mod(t, 1.0)
        return np.where(tau < 0.5, -1.0 + 4.0 * tau, 3.0 - 4.0 * tau)

    def v(self, t):
        return np.where(np.mod(t, 1.0) < 0.5, 4.0, -4.0)

    def seg(self, t):
        return np.floor(2.0 * np.asarray(t)).astype(np.int64) % 2

    def crit(self, t0, w):
        t0 = np.asarray(t0, dtype=float)
        base = np.floor(2.0 * t0)[:, None] / 2.0
        cand = base + np.array([0.5, 1.0, 1.5])[None, :]
        ok = (cand > t0[:, None]) & (cand < t0[:, None] + 1.0)
        return np.where(ok, cand, np.nan)


class _Sine(_Waveform):
    name, u, U, special = "sine", math.pi * math.sqrt(2.0), 2 * math.pi, (0.0, 0.25, 0.5, 0.75)

    def z(self, t):
        return np.sin(_TWO_PI * t)

    def v(self, t):
        return _TWO_PI * np.cos(_TWO_PI * t)

    def zv(self, t):
        a = _TWO_PI * t       # the argument formed once (same values as z and v form it)
        return np.sin(a), _TWO_PI * np.cos(a)

    def crit(self, t0, w):
        t0 = np.asarray(t0, dtype=float)
        w = np.asarray(w, dtype=float)
        r = (w if w.shape == t0.shape else np.broadcast_to(w, t0.shape)) / _TWO_PI
        inside = np.abs(r) < _ONE
        ph = np.arccos(np.minimum(np.maximum(r, -_ONE), _ONE)) / _TWO_PI   # (= np.clip, cheaper)
        # k +- ph for k = floor(t0) + (0, 1, 2), without floor(t0) - ph (<= t0) and floor(t0) + 2 + ph
        # (>= t0 + 1), which never lie inside; the rest is in increasing order (ph <= 1/2)
        f = np.floor(t0)[:, None]
        ph, f1 = ph[:, None], f + _ONE
        cand = np.concatenate([f + ph, f1 - ph, f1 + ph, (f + _TWO) - ph], axis=1)
        ok = inside[:, None] & (cand > t0[:, None]) & (cand < t0[:, None] + _ONE)
        return np.where(ok, cand, np.nan)


WAVEFORMS = {"triangle": _Triangle(), "sine": _Sine()}
# the Newton loop's constants as numpy scalars (same values; a Python float costs a conversion per use)
_TWO_PI, _HALF, _ONE, _TWO, _ZERO, _TOL_T = (np.float64(v) for v in (2 * np.pi, 0.5, 1.0, 2.0, 0.0, 4e-16))


def _any_row(a):
    """a.any(axis=1) for a narrow boolean (n, m): OR of its columns (numpy reduces short rows slowly)."""
    out = a[:, 0].copy()
    for k in range(1, a.shape[1]):
        out |= a[:, k]
    return out


def _bracket(wf, ts, zs, w):
    """(has, lo, hi, d_hi, z_hi) for the first hit in (ts, ts + 1] of the line z = zs + w (t - ts):
    has: it is caught; then line - plate is monotone on [lo, hi], > 0 at lo, d_hi <= 0 at hi."""
    cr = wf.crit(ts, w)
    t1 = ts + _ONE
    pts = np.sort(np.concatenate([cr, t1[:, None]], axis=1), axis=1)  # nan sorts last
    m = pts.shape[1]
    while m > 1 and np.isnan(pts[:, m - 1]).all():   # all-nan columns: no use
        m -= 1
    pts = np.ascontiguousarray(pts[:, :m])
    zp = wf.z(pts)
    d = zs[:, None] + w[:, None] * (pts - ts[:, None]) - zp
    neg = (d <= 0) & np.isfinite(pts)
    # the first breakpoint after a reflection is a maximum of d (d grows right after the hit); a
    # value <= 0 there is round-off of a breakpoint very close to ts, never a crossing
    neg[:, 0] &= ~(pts[:, 0] < t1)
    has = _any_row(neg)
    j = np.argmax(neg, axis=1)
    at = np.arange(len(ts)) * m + j      # flat index of (row, j)
    hi = np.take(pts, at)
    lo = np.where(j > 0, np.take(pts, at - 1), ts)
    return has, np.where(has, lo, ts), np.where(has, hi, t1), np.take(d, at), np.take(zp, at)


def _next_hit(wf, ts, zs, w):
    """First t in (ts, ts + 1] where the line z = zs + w (t - ts) meets the plate (nan: escapes).

    After a reflection the particle rises faster than the plate; if it is not caught within one
    period it never is, since line - plate grows by w > 0 per period (w <= 0: always caught)."""
    return _hit(wf, ts, zs, w)[0]


def _hit(wf, ts, zs, w, locate=True):
    """(t, z(t)) of :func:`_next_hit` (z as wf.z gives it, formed on the way). locate=False: only
    whether it is caught (t is the right end of the hit's bracket, not the hit)."""
    has, lo, hi, dx, x = _bracket(wf, ts, zs, w)
    if not locate:
        return np.where(has, hi, np.nan), x
    # safeguarded Newton from hi, iterated on the still unconverged entries only (per-entry
    # arithmetic as in a masked loop over all; fewer numpy calls on fewer entries)
    x, zx = hi.copy(), x
    li = np.flatnonzero(has & (hi - lo > 0) & (dx != 0))
    if li.size:
        X, D, L, R, T, Z, W = x[li], dx[li], lo[li], hi[li], ts[li], zs[li], w[li]
        V = wf.v(X)
        tol = 1e-15 * (1.0 + np.abs(W))
        nonneg = ts.min() >= 0          # then R >= ts >= 0: |R| = R
        with np.errstate(divide="ignore", invalid="ignore"):
            for _ in range(200):   # (L, R, X are this loop's own arrays: updated in place)
                X = X - D / (W - V)
                # bisect where the step leaves (L, R) (D != 0 here, so X is never nan; +-inf is outside)
                bad = (X <= L) | (X >= R)
                if np.count_nonzero(bad):   # mostly the first step only (from a tangency, W = V)
                    np.putmask(X, bad, _HALF * (L + R))
                zX, V = wf.zv(X)
                D = Z + W * (X - T) - zX
                pos = D > _ZERO
                np.putmask(L, pos, X)
                np.putmask(R, ~pos, X)
                keep = (R - L > _TOL_T * (_ONE + (R if nonneg else np.abs(R)))) & (np.abs(D) > tol)
                nk = np.count_nonzero(keep)
                if nk < keep.size:
                    x[li], zx[li] = X, zX
                    if not nk:
                        break
                    sel = keep.nonzero()[0]   # (one nonzero and ten integer gathers: cheaper than ten boolean ones)
                    li = li[sel]
                    X, D, L, R, T, Z, W, V, tol = (X[sel], D[sel], L[sel], R[sel], T[sel], Z[sel], W[sel],
                                                   V[sel], tol[sel])
            else:
                x[li], zx[li] = X, zX
    return np.where(has, x, np.nan), zx


_MAX_HITS = 120      # beyond: the particle rides the plate (relative speed -> 0) and leaves at max|V_b|
_SIG_HITS = 12       # collision sequences are told apart up to this many hits


def _trajectories(wf, c, th, max_hits=_MAX_HITS):
    """First hits at phases th of particles arriving with speeds c: (valid, weight, gain, sig).

    valid: a genuine first hit (V_b + c > 0 and the backward flight line stays above the plate for
    one period, which suffices by periodicity); weight = V_b(th) + c (hit rate per unit phase);
    gain = (w_final^2 - c^2)/2; sig: signature of the collision sequence (hit count up to
    _SIG_HITS and the smooth pieces of the plate motion hit), constant where the integrand is smooth.
    A particle still caught after _MAX_HITS hits moves with the plate at vanishing relative speed
    (plate frame: elastic bouncing in the plate's inertial force) and leaves it at max |V_b|.
    max_hits=_SIG_HITS gives the same sig (fixed after _SIG_HITS hits) but not the same gain."""
    th = np.asarray(th, dtype=float).ravel()
    c = np.broadcast_to(np.asarray(c, dtype=float), th.shape).ravel()
    n = th.size
    zh, vh = wf.z(th), wf.v(th)
    weight = vh + c
    valid = weight > 0
    cb = wf.crit(th - 1.0, -c)
    db = zh[:, None] + c[:, None] * (th[:, None] - cb) - wf.z(cb)
    valid &= ~_any_row(np.isfinite(cb) & (db <= 0) & (cb < th[:, None]))
    w = 2.0 * vh + c
    nh = np.ones(n, dtype=np.int64)
    sig = wf.seg(th).astype(np.int64)
    # the state of the particles still caught, compressed (same per-particle arithmetic as a masked loop)
    idx = np.flatnonzero(valid & (w < wf.U))
    t, z, wc = th[idx], zh[idx], w[idx]
    # in sig-only runs the last hit's time matters only through seg: no root needed if seg is constant
    flat = type(wf).seg is _Waveform.seg   # one smooth piece: seg adds nothing to sig
    last = max_hits - 1 if max_hits <= _SIG_HITS and flat else -1
    for k in range(1, max_hits):
        if not idx.size:
            break
        tn, zn = _hit(wf, t, z, wc, locate=k != last)
        hit = np.isfinite(tn)
        if np.count_nonzero(hit) < hit.size:
            idx, tn, zn, wc = idx[hit], tn[hit], zn[hit], wc[hit]
        t, z = tn, zn
        wc = _TWO * wf.v(tn) - wc
        w[idx] = wc
        nh[idx] += 1
        if k < _SIG_HITS and not flat:
            sig[idx] += wf.seg(tn) << k
        go = wc < wf.U
        if np.count_nonzero(go) < go.size:
            idx, t, z, wc = idx[go], t[go], z[go], wc[go]
    ride = np.zeros(n, dtype=bool)
    ride[idx] = True
    w = np.where(ride, wf.U, w)   # riding limit
    sig = np.where(valid, np.minimum(nh, _SIG_HITS) * (1 << _SIG_HITS) + sig, -1)
    return valid, np.where(valid, weight, 0.0), 0.5 * (w * w - c * c), sig


def _signature(wf, c, th):
    """sig of :func:`_trajectories` alone: hits beyond the _SIG_HITS-th do not change it."""
    return _trajectories(wf, c, th, max_hits=_SIG_HITS)[3]


_BISECT_STEPS = 56     # grid cells are at most 1/M wide: 2^-56 / M is below one ulp
_BISECT_ROUNDS = 64    # changes of the collision sequence looked for per grid cell
_TREE_BUDGET = 2048    # signature evaluations per bisection call (speed only: results do not depend on it)


def _breakpoints(wf, cs, ic, lo, hi, s_lo, s_hi, budget=None):
    """Phases where _signature changes, between lo and hi of grid cells (speed cs[ic]) whose end
    signatures s_lo != s_hi: (index into cs, phase) of each change found.

    Plain bisection to machine precision, kept to the sig(lo) == s_lo test, then again right of the
    change found while its sig differs from s_hi (islands), up to _BISECT_ROUNDS changes a cell.
    Its result is reproduced exactly but with fewer, larger calls: each call evaluates the whole
    tree of the next k midpoints (formed as bisection forms them) and replays k steps on it; a
    bracket with no float inside stops (further steps would not move it), a new round starts at
    once, and k grows as fewer brackets remain."""
    budget = budget or _TREE_BUDGET
    cell_hi, right_sig = hi.copy(), s_hi.copy()
    rem = np.full(ic.size, _BISECT_STEPS)
    rounds = np.ones(ic.size, dtype=np.int64)
    br_c, br_t = [], []
    while ic.size:
        n = ic.size
        # k levels a call, k / (budget + n (2^k - 1)) largest: a call's fixed cost is that of about
        # `budget` evaluations (numpy's per-call overhead in the Newton loops)
        k = max(range(1, int(rem.max()) + 1), key=lambda k: k / (budget + n * (2.0 ** k - 1)))
        B = np.stack([lo, hi], axis=1)
        for _ in range(k):
            nb = np.empty((n, 2 * B.shape[1] - 1))
            nb[:, 0::2], nb[:, 1::2] = B, 0.5 * (B[:, :-1] + B[:, 1:])
            B = nb
        S = np.empty(B.shape, dtype=np.int64)
        S[:, 0], S[:, -1] = s_lo, s_hi
        S[:, 1:-1] = _signature(wf, np.repeat(cs[ic], B.shape[1] - 2), B[:, 1:-1].ravel()).reshape(n, -1)
        rows = np.arange(n)
        a, b = np.zeros(n, dtype=np.int64), np.full(n, B.shape[1] - 1)
        for step in range(k):
            m = (a + b) // 2
            same = S[rows, m] == s_lo
            go = step < rem
            a, b = np.where(go & same, m, a), np.where(go & ~same, m, b)
        lo, hi, s_hi = B[rows, a], B[rows, b], S[rows, b]
        rem -= k
        mid = 0.5 * (lo + hi)
        done = (rem <= 0) | (mid == lo) | (mid == hi)
        if not done.any():
            continue
        br_c.append(ic[done])
        br_t.append(hi[done])
        more = done & (s_hi != right_sig) & (rounds < _BISECT_ROUNDS)   # a further change right of hi
        lo, s_lo = np.where(more, hi, lo), np.where(more, s_hi, s_lo)
        hi, s_hi = np.where(more, cell_hi, hi), np.where(more, right_sig, s_hi)
        rem, rounds = np.where(more, _BISECT_STEPS, rem), rounds + more
        keep = ~done | more
        ic, lo, hi, s_lo, s_hi, cell_hi, right_sig, rem, rounds = (
            v[keep] for v in (ic, lo, hi, s_lo, s_hi, cell_hi, right_sig, rem, rounds))
    if not br_c:
        return np.zeros(0, dtype=int), np.zeros(0)
    return np.concatenate(br_c), np.concatenate(br_t)


def plate_flux_integrals(c, waveform, M=256, order=24, extra=False):
    """(I, J) = int_0^1 (V_b + c) valid (gain, 1) d(phase) for incoming speeds c (array, units a f).

    extra=True also returns P = int (V_b + c) valid (c + w_final) and H = int (V_b + c) valid n_hits
    (momentum given and plate hits per arrival, times c; n_hits counted up to _SIG_HITS), used by
    granular.corrections.

    J must equal c (every arriving particle hits once first); I / c is the mean energy gain per
    particle. The phase integral is split where the collision sequence changes (located by
    bisection to machine precision, islands inside a grid cell included) and at the waveform's
    special phases; on each piece t = a + (b-a)(1 - cos(pi s))/2 (which also removes square-root
    end-point singularities of grazing hits) and Gauss-Legendre in s. Vectorised over c."""
    wf = WAVEFORMS[waveform] if isinstance(waveform, str) else waveform
    cs = np.atleast_1d(np.asarray(c, dtype=float))
    grid = _phase_grid(wf, M)
    ng = grid.size
    sig = _signature(wf, np.repeat(cs, ng), np.tile(grid, cs.size)).reshape(cs.size, ng)
    ic, jc = np.nonzero(sig[:, :-1] != sig[:, 1:])
    br_c, br_t = _breakpoints(wf, cs, ic, grid[jc], grid[jc + 1], sig[ic, jc], sig[ic, jc + 1])
    return _flux_quadrature(wf, cs, br_c, br_t, order, extra)


def _phase_grid(wf, M):
    """The phases where the signature is first evaluated: uniform nodes plus geometric clusters at
    the special phases (windows of first hits of slow particles, just before the plate's top, and
    re-hit islands sit next to them and shrink to zero width as c -> 0 or at thresholds of c)."""
    sp = np.asarray(wf.special, float)
    geo = np.ldexp(1.0, -np.arange(7, 52, 2))
    grid = np.unique(np.mod(np.concatenate([np.linspace(0.0, 1.0, M + 1)[:-1], sp,
                                            (sp[:, None] + geo[None, :]).ravel(),
                                            (sp[:, None] - geo[None, :]).ravel()]), 1.0))
    return np.append(grid, 1.0)


def _flux_quadrature(wf, cs, br_c, br_t, order, extra, trajectories=None):
    """The integrals of :func:`plate_flux_integrals` given the breakpoints (br_c: index into cs,
    br_t: phase); ``trajectories`` defaults to :func:`_trajectories`."""
    trajectories = trajectories or _trajectories
    nc = cs.size
    sl, wl = special.roots_legendre(order)
    s01 = 0.5 * (sl + 1.0)
    tau = 0.5 * (1.0 - np.cos(np.pi * s01))
    dtau = 0.25 * np.pi * np.sin(np.pi * s01) * wl
    base = np.concatenate([[0.0, 1.0], np.asarray(wf.special, float)])
    I, J = np.zeros(nc), np.zeros(nc)
    pieces_c, pieces_a, pieces_b = [], [], []
    for k in range(nc):
        edges = np.unique(np.concatenate([base, br_t[br_c == k]]))
        pieces_c.append(np.full(edges.size - 1, k))
        pieces_a.append(edges[:-1])
        pieces_b.append(edges[1:])
    pc, pa, pb = (np.concatenate(v) for v in (pieces_c, pieces_a, pieces_b))
    nodes = pa[:, None] + (pb - pa)[:, None] * tau[None, :]
    wts = (pb - pa)[:, None] * dtau[None, :]
    _, weight, gain, sg = trajectories(wf, np.repeat(cs[pc], order), nodes.ravel())
    weight, gain = weight.reshape(nodes.shape), gain.reshape(nodes.shape)
    np.add.at(I, pc, np.sum(wts * weight * gain, axis=1))
    np.add.at(J, pc, np.sum(wts * weight, axis=1))
    if not extra:
        return I, J
    cn = np.repeat(cs[pc], order).reshape(nodes.shape)
    mom = cn + np.sqrt(np.maximum(cn * cn + 2.0 * gain, 0.0))        # c + w_final
    nh = np.maximum(sg.reshape(nodes.shape) >> _SIG_HITS, 0)
    P, H = np.zeros(nc), np.zeros(nc)
    np.add.at(P, pc, np.sum(wts * weight * mom, axis=1))
    np.add.at(H, pc, np.sum(wts * weight * nh, axis=1))
    return I, J, P, H


def eta_ballistic(y, waveform, **kw):
    """eta(y) = I(c)/u^3 at c = y u (the integrand of psi; see MODEL.md)."""
    wf = WAVEFORMS[waveform] if isinstance(waveform, str) else waveform
    y = np.atleast_1d(np.asarray(y, dtype=float))
    return plate_flux_integrals(y * wf.u, wf, **kw)[0] / wf.u**3


_PSI_FLUX_NORM = 0.5   # psi = _PSI_FLUX_NORM x^2 int eta e^{-x^2 y^2} dy; 1/2 reproduces [f3] (MODEL.md: normalisation)


@lru_cache(maxsize=None)
def _eta_table(waveform, n_cheb=32, n_panels=40, order=10, M=128):
    """eta of the ballistic model, tabulated once per process (a few seconds for the sine).

    [0, Y1] (Y1 = 1, where eta is smooth in s = sqrt(y/Y1)): Chebyshev interpolant of eta / y in s;
    [Y1, 3U/u]: composite Gauss-Legendre nodes (panel edges include U/u and 2U/u, the kinks of the
    triangle's eta); beyond 3U/u eta = 4 y <V_b^2>/u^2 = 4y exactly (no re-hits, all hits first hits).
    eta of the sine has further kinks in (1, 3.2) that the panels do not resolve exactly: the
    composite rule's error there is O(h^2) (measured in scripts/theory_accuracy.py)."""
    wf = WAVEFORMS[waveform]
    Y1, Ytop = min(1.0, wf.U / wf.u), 3.0 * wf.U / wf.u
    k = np.arange(n_cheb)
    xc = np.cos(np.pi * (k + 0.5) / n_cheb)
    s = 0.5 * (xc + 1.0)
    edges = np.unique(np.concatenate([np.linspace(Y1, Ytop, n_panels + 1), [wf.U / wf.u, 2 * wf.U / wf.u]]))
    xl, wl = special.roots_legendre(order)
    a, b = edges[:-1], edges[1:]
    yB = (a[:, None] + 0.5 * (b - a)[:, None] * (xl[None, :] + 1.0)).ravel()
    wB = (0.5 * (b - a)[:, None] * wl[None, :]).ravel()
    yA = Y1 * s * s
    eta = eta_ballistic(np.concatenate([yA, yB]), wf, M=M)
    coefA = np.polynomial.chebyshev.chebfit(xc, eta[:n_cheb] / yA, n_cheb - 1)
    return Y1, coefA, yB, wB, eta[n_cheb:], Ytop


@lru_cache(maxsize=None)
def _legendre(n):
    """Gauss-Legendre nodes and weights on [-1, 1], computed once (read-only)."""
    xs, ws = special.roots_legendre(n)
    xs.flags.writeable = ws.flags.writeable = False
    return xs, ws


def psi_ballistic(gamma, waveform, **table):
    """psi(gamma) of the ballistic plate model for ``waveform`` ('sine' or 'triangle')."""
    g = np.atleast_1d(np.asarray(gamma, dtype=float))
    if np.any(~(g > 0)):
        raise ValueError("gamma must be > 0")
    Y1, coefA, yB, wB, etaB, Ytop = _eta_table(waveform, **table)
    x = 1.0 / g
    # [0, Y1] in s = sqrt(y / Y1): dy = 2 Y1 s ds; e^{-x^2 y^2} < e^{-81} beyond y = 9/x
    smax = np.sqrt(np.minimum(Y1, 9.0 / x) / Y1)
    sl, wl = _legendre(96)
    ss = 0.5 * smax[:, None] * (sl[None, :] + 1.0)
    yy = Y1 * ss * ss
    etaA = yy * np.polynomial.chebyshev.chebval(2.0 * ss - 1.0, coefA)
    partA = 0.5 * smax * np.sum(wl[None, :] * etaA * np.exp(-(x[:, None] * yy) ** 2) * 2.0 * Y1 * ss, axis=1)
    partB = np.sum(wB[None, :] * etaB[None, :] * np.exp(-(x[:, None] * yB[None, :]) ** 2), axis=1)
    out = np.exp(-(x * Ytop) ** 2) + _PSI_FLUX_NORM * x * x * (partA + partB)   # tail: eta = 4y
    return out if np.ndim(gamma) else float(out[0])


def psi_sine(gamma):
    """psi(gamma) for sinusoidal driving from the ballistic plate model (the model of [f3])."""
    return psi_ballistic(gamma, "sine")


def psi(gamma, drive, psi_model="exact"):
    """psi(gamma) of eq. (13). psi_model: 'exact' ([f3] / the same model for the sine) or 'unity'."""
    if psi_model not in PSI_MODELS:
        raise ParameterError("psi_model", f"unknown psi_model {psi_model!r}; choose one of {PSI_MODELS}")
    if drive not in DRIVES:
        raise ParameterError("drive", f"unknown drive {drive!r}; choose one of {DRIVES}")
    g = np.asarray(gamma, dtype=float)
    if psi_model == "unity":
        return np.ones_like(g) if g.ndim else 1.0
    return psi_triangle(g) if drive == "triangle" else psi_sine(g)
