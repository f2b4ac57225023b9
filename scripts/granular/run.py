"""The Python side of a run: initial state, warm-up, sampling in batches, adaptive stop, results.

``simulate(physics, control, diagnostics)`` returns an ``xarray.Dataset`` laid out as described
in :mod:`granular.io`. The event loop itself is :func:`granular.engine.run_events`.
"""
from __future__ import annotations

import contextlib
import fcntl
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from . import engine
from . import stats
from .io import Frame, provenance
from .params import Diagnostics, ParameterError, Physics, RunControl, lattice_sites

N_BATCHES = 256          # sampling is split into this many batches (profile errors, adaptivity)
MIN_BATCHES = 32         # never stop on target before this many batches
MAX_CELLS = 4_000_000
CALL_CPU_S = 0.5        # target CPU seconds per event-loop call (granularity of the CPU budget)
NO_EVENT_LIMIT = 2 ** 62
RUNAWAY_FACTOR = 3.0     # kinetic energy up this much over the sample, monotonically: no steady state


@dataclass
class State:
    """All arrays of one simulation (names as in engine.py's docstring)."""

    pos: np.ndarray
    vel: np.ndarray
    tp: np.ndarray
    tlast: np.ndarray
    ncoll: np.ndarray
    ev_t: np.ndarray
    coll_t: np.ndarray
    cross_t: np.ndarray
    cross_face: np.ndarray
    ev_type: np.ndarray
    ev_partner: np.ndarray
    ev_pcount: np.ndarray
    tree: np.ndarray
    tree_t: np.ndarray
    cell_of: np.ndarray
    cell_head: np.ndarray
    cell_next: np.ndarray
    cell_prev: np.ndarray
    cell_occ: np.ndarray
    plate_t: np.ndarray
    plate_n: np.ndarray
    P: np.ndarray
    I: np.ndarray
    C: np.ndarray
    scratch: tuple = field(default_factory=engine.predict_scratch)    # engine.predict's work arrays
    acc: np.ndarray = field(default_factory=lambda: np.zeros(engine.NA))    # engine.A_* (run_events' acc)
    t_offset: float = 0.0       # simulated time removed by rebasing

    kv: dict = field(default_factory=dict)   # the PARTICLE_FIELDS views the kernels get (make_state)

    def _k(self, name):
        return self.kv[name]

    def arrays(self):
        k = self._k
        return (k("pos"), k("vel"), k("tp"), k("tlast"), k("ncoll"), self.ev_t, self.coll_t,
                self.cross_t, self.cross_face, self.ev_type, self.ev_partner, self.ev_pcount, self.tree, self.tree_t,
                k("cell_of"), self.cell_head, k("cell_next"), k("cell_prev"), self.cell_occ, k("plate_t"),
                k("plate_n"), self.P, self.I, self.C, *self.scratch)

    def predict_args(self):
        """The arguments of engine.predict_all after its time."""
        k = self._k
        return (k("pos"), k("vel"), k("tp"), k("ncoll"), self.ev_t, self.coll_t, self.cross_t, self.cross_face,
                self.ev_type, self.ev_partner, self.ev_pcount, self.tree, self.tree_t, k("cell_of"), self.cell_head,
                k("cell_next"), self.cell_occ, k("plate_t"), k("plate_n"), self.P, self.I, self.C, *self.scratch)

    def synchronise(self, t=None):
        """Move every particle to time t (default: now), so that pos and vel are current."""
        k = self._k
        engine.synchronise(self.now if t is None else t, k("pos"), k("vel"), k("tp"), self.N, self.P)

    @property
    def N(self):
        return int(self.I[engine.I_N])

    @property
    def now(self):
        return float(self.ev_t[self.tree[1]])


def default_T0(ph: Physics) -> float:
    """Initial temperature when none is given: of the order of the steady state."""
    if ph.boundary == "periodic":
        return 1.0
    if ph.drive == "static" or ph.a == 0:
        return ph.g * 10.0 * ph.r_p
    vmax = ph.a * ph.omega if ph.drive == "sine" else 4.0 * ph.a * ph.f
    return 0.5 * vmax ** 2


COLUMN_OCCUPANCY = 2.5   # particles per cell column of a large box (see cell_width)


def cell_width(ph: Physics, ctrl: RunControl) -> float:
    """Cell width: ``ctrl.cell_width`` if set, else for a box one column over the whole bottom up
    to N = 100 (crossings would cost more than the pair checks they save; its layers are re-cut
    after the warm-up, layer_height), and beyond about
    COLUMN_OCCUPANCY particles per column (the gas lies on the plate: one-diameter cells make most
    events crossings, 13 per collision at N = 140 in the Fig. 4 box; measured in that box at
    N = 140-1000, interleaved: 1.08-1.6 times the one-diameter cells' collisions/s at N <= 300,
    the same within noise at N >= 500); periodic: one diameter (at least 2 r_p is enforced).
    The physics does not depend on it."""
    if ctrl.cell_width > 0:
        return ctrl.cell_width
    if ph.boundary == "box" and ph.N <= 100:
        return ph.L
    if ph.boundary == "box":
        columns = max(1, round(math.sqrt(ph.N / COLUMN_OCCUPANCY)))
        return ph.L / (columns + 0.5)           # make_state rounds L / width down to `columns`
    return 2.0 * ph.r_p


# Layer height of a one-column box (layer_height): what an event and a collision cost, in pair
# tests, fitted to interleaved timings of 6 runs x 6 heights (MODEL.md, "Cell layers"); a
# performance model only, the trajectories do not depend on it.
LAYER_EVENT_COST = 20.0
LAYER_FIXED_COST = 48.0
LAYER_MIN_GAIN = 1.05    # re-layered only for a modelled gain above the model's error (up to 5 %)
LAYER_MAX_SPLIT = 12     # heights tried: wz / k for k = 1 .. this (and at least a diameter)


def layer_snapshot(st: State):
    """(heights above the lowest layer's floor, v_z) of all particles now: what layer_cost reads."""
    x, vz = _positions_at(st, st.now)
    return x[:, 2] - st.P[engine.P_ZBASE], vz


def layer_count(ncz0: int, wz0: float, wz: float) -> int:
    """Layers of height wz over the height of ncz0 layers of wz0."""
    return max(2, min(int(math.ceil(ncz0 * wz0 / wz - 1e-9)), MAX_CELLS))


def layer_cost(snaps, wz, ncz, rates) -> float:
    """Modelled CPU per unit time, in pair tests, of layers of height ``wz`` (``ncz`` of them) for
    the snapshots ``snaps`` (layer_snapshot's): an event costs LAYER_EVENT_COST, a collision
    LAYER_FIXED_COST more, a scan tests the particles of the 3 layers around the particle, a
    crossing those of the layer entered. ``rates``: (collisions, full scans = 2 pairs + walls +
    plate + stale events, other events = stale events + sample ticks) per unit time."""
    coll, scans, other = rates
    s3 = s1 = cross = 0.0
    for zr, vr in snaps:
        c = np.clip(np.floor(zr / wz).astype(np.int64), 0, ncz - 1)
        n = np.bincount(c, minlength=ncz + 1).astype(float)
        below = np.concatenate(([0.0], n[:-1]))[c]
        above = n[c + 1]
        s3 += (below + n[c] + above - 1.0).mean()
        s1 += 0.5 * (below + above).mean()
        cross += np.abs(vr[c < ncz - 1]).sum() / wz         # the top layer has no ceiling
    s3, s1, cross = s3 / len(snaps), s1 / len(snaps), cross / len(snaps)
    return (LAYER_FIXED_COST * coll + LAYER_EVENT_COST * (coll + other + cross) + scans * s3
            + cross * s1)


def layer_rates(dC, t: float, tick_rate: float):
    """layer_cost's rates from the counters ``dC`` gathered over t simulated seconds and the
    sampler's ticks per second."""
    pp, rest = dC[engine.C_PP], dC[engine.C_WALL] + dC[engine.C_PLATE]
    return (pp + rest) / t, (2 * pp + rest + dC[engine.C_INVALID]) / t, dC[engine.C_INVALID] / t + tick_rate


def layer_height(snaps, wz0, ncz0, d, rates):
    """(height, modelled gain): the layer height of a one-column box, among wz0 / k (k = 1 ..
    LAYER_MAX_SPLIT, at least a diameter d), of least layer_cost for these snapshots, if it is
    modelled to cost LAYER_MIN_GAIN times less than wz0; else wz0 (and its gain 1)."""
    base = layer_cost(snaps, wz0, ncz0, rates)
    best, best_cost = wz0, base
    for k in range(2, LAYER_MAX_SPLIT + 1):
        wz = wz0 / k
        if wz < d:
            break
        cost = layer_cost(snaps, wz, layer_count(ncz0, wz0, wz), rates)
        if cost < best_cost:
            best, best_cost = wz, cost
    gain = base / best_cost
    return (best, gain) if gain >= LAYER_MIN_GAIN else (wz0, 1.0)


def relayout(st: State, wz: float):
    """Re-bin a one-column box into layers of height wz (the same total height) at the current
    time and schedule every particle's events anew: the trajectories are the same, only which
    pairs are tested changes (round-off aside)."""
    P, I, k = st.P, st.I, st._k
    if I[engine.I_NCX] != 1 or I[engine.I_PERIODIC]:
        raise ValueError("relayout is for a one-column box")
    if not wz >= 2.0 * P[engine.P_R]:
        raise ValueError(f"layers must be at least a diameter high, got {wz:g} m")   # else pairs are missed
    ncz = layer_count(I[engine.I_NCZ], P[engine.P_WZ], wz)
    t = st.now
    P[engine.P_WZ], I[engine.I_NCZ] = wz, ncz
    st.cell_head = np.full(ncz, -1, dtype=st.cell_head.dtype)
    st.cell_occ = np.zeros(ncz // 64 + 1, dtype=np.uint64)
    for f in ("cell_of", "cell_next", "cell_prev"):
        k(f)[:] = -1
    x, _ = _positions_at(st, t)
    for i in range(st.N):
        c = engine.cell_of_position(x[i, 0], x[i, 1], x[i, 2], P, I)
        engine.cell_insert(i, c, k("cell_of"), st.cell_head, k("cell_next"), k("cell_prev"), st.cell_occ)
    engine.predict_all(t, *st.predict_args())


def _positions_at(st: State, t: float):
    """Positions (N x 3) and v_z of all particles at time t, leaving the state alone."""
    dt = t - st.tp
    g = st.P[engine.P_G]
    x = st.pos + st.vel * dt[:, None]
    x[:, 2] -= 0.5 * g * dt * dt
    return x, st.vel[:, 2] - g * dt


def initial_positions(ph: Physics, rng) -> np.ndarray:
    """Non-overlapping random positions: a jittered simple-cubic lattice (filled from the plate
    upwards in the box; random sites in the periodic cube)."""
    N, r, L = ph.N, ph.r_p, ph.L
    d = 2.0 * r
    if ph.boundary == "periodic":
        n1 = int(math.floor(L / (d * (1.0 + 1e-6))))
        sites = lattice_sites(N, L, r, periodic=True)
        idx = np.sort(rng.choice(sites, size=N, replace=False))
        sp = L / n1
        ijk = np.stack([idx % n1, (idx // n1) % n1, idx // (n1 * n1)], axis=1)
        jit = 0.45 * (sp - d)
        return (ijk + 0.5) * sp + rng.uniform(-jit, jit, size=(N, 3))
    n1 = int(math.floor((L - d) / (d * 1.02))) + 1
    sp = (L - d) / (n1 - 1) if n1 > 1 else 0.0
    spz = 1.05 * d
    idx = np.arange(N)
    ijk = np.stack([idx % n1, (idx // n1) % n1, idx // (n1 * n1)], axis=1).astype(float)
    pos = np.empty((N, 3))
    pos[:, 0] = r + ijk[:, 0] * sp if n1 > 1 else L / 2
    pos[:, 1] = r + ijk[:, 1] * sp if n1 > 1 else L / 2
    pos[:, 2] = ph.a + r + 0.05 * d + ijk[:, 2] * spz
    jit = 0.45 * (sp - d) if n1 > 1 else 0.0
    jit = min(jit, r)
    pos[:, :2] += rng.uniform(-jit, jit, size=(N, 2)) if jit > 0 else 0.0
    pos[:, :2] = np.clip(pos[:, :2], r, L - r)
    pos[:, 2] += rng.uniform(0.0, 0.02 * d, size=N)
    return pos


RECORD = engine.RECORD           # one 128-byte record per calendar slot (see engine.RECORD)


# the RECORD fields that are per particle (State keeps views of the first N records)
PARTICLE_FIELDS = ("pos", "vel", "tp", "tlast", "ncoll", "cell_of", "cell_next", "cell_prev", "plate_t", "plate_n")


def particle_records(n: int) -> np.ndarray:
    """n zeroed RECORDs starting on a 64-byte boundary (so each record is exactly two lines)."""
    buf = np.zeros(n * RECORD.itemsize + 64, dtype=np.uint8)
    off = (-buf.ctypes.data) % 64
    return buf[off:off + n * RECORD.itemsize].view(RECORD)


def make_state(ph: Physics, ctrl: RunControl, diag: Diagnostics, T0: float | None = None,
               pos=None, vel=None) -> State:
    """Build the arrays, cells and event calendar for a fresh run at time 0."""
    rng = np.random.default_rng(ctrl.seed)
    N, r, L = ph.N, ph.r_p, ph.L
    periodic = ph.boundary == "periodic"
    T0 = default_T0(ph) if T0 is None else T0
    if pos is None:
        pos = initial_positions(ph, rng)
    if vel is None:
        vel = rng.normal(0.0, math.sqrt(T0), size=(N, 3))
        if periodic and N > 1:
            vel -= vel.mean(axis=0)
            vel *= math.sqrt(3 * N * T0 / (vel ** 2).sum())
    pos = np.ascontiguousarray(pos, dtype=float)
    vel = np.ascontiguousarray(vel, dtype=float)

    d = 2.0 * r
    wmin = max(d, cell_width(ph, ctrl))
    ncx = max(1, int(math.floor(L / (wmin * (1.0 + 1e-9)))))
    wx = L / ncx
    if periodic:
        if ncx < 3:
            raise ParameterError("L", f"the periodic cube needs L >= 3 diameters, got L/(2 r_p) = {L / d:.3f}")
        ncz, wz, zbase = ncx, wx, 0.0
    else:
        wz = wx
        zbase = -ph.a
        H = max(float(pos[:, 2].max()) + 2 * d, 30.0 * T0 / ph.g, diag.z_max, 20 * d) - zbase
        ncz = int(math.ceil(H / wz)) + 1
        ncz = max(2, min(ncz, MAX_CELLS // (ncx * ncx)))
    M = 8                           # calendar slots: the N particles and the sampler, padded to 8^D
    while M < N + 1:
        M *= 8

    P = np.zeros(engine.NP)
    P[engine.P_L], P[engine.P_R], P[engine.P_G] = L, r, ph.g
    P[engine.P_EP], P[engine.P_EW], P[engine.P_A], P[engine.P_OMEGA] = ph.e_p, ph.e_w, ph.a, ph.omega
    P[engine.P_WX], P[engine.P_WZ], P[engine.P_ZBASE] = wx, wz, zbase
    P[engine.P_TC], P[engine.P_VSTICK], P[engine.P_DT] = ctrl.t_c, ctrl.v_stick, ctrl.dt_sample
    P[engine.P_ZMIN], P[engine.P_DZ] = diag.z_min, diag.dz
    P[engine.P_HZLO], P[engine.P_HZHI], P[engine.P_HVMAX] = diag.hist_z_lo, diag.hist_z_hi, diag.hist_v_max
    P[engine.P_T0S] = 0.0
    I = np.zeros(engine.NI, dtype=np.int64)
    I[engine.I_N], I[engine.I_NCX], I[engine.I_NCZ], I[engine.I_PERIODIC] = N, ncx, ncz, int(periodic)
    I[engine.I_DRIVE] = engine.DRIVE_CODES[ph.drive if ph.a > 0 else "static"]
    I[engine.I_M] = M
    I[engine.I_NZB], I[engine.I_NHB] = diag.n_zbins, diag.hist_bins
    I[engine.I_PROF], I[engine.I_HIST], I[engine.I_BUDGET] = int(diag.profiles), int(diag.hist), int(diag.budget)
    I[engine.I_KS], I[engine.I_SUB] = 1, 1
    I[engine.I_PLATE_CAP] = engine.MAX_PLATE_ITER

    ix = np.int32                   # indices (particles, slots, cells, kinds): half the cache footprint
    rec = particle_records(M)
    rec["pos"][:N] = pos
    rec["vel"][:N] = vel
    rec["tlast"] = -np.inf
    rec["coll_t"] = np.inf
    rec["cross_t"] = np.inf
    rec["cross_face"] = -1
    rec["ev_partner"] = -1
    rec["cell_of"] = -1
    rec["cell_next"] = -1
    rec["cell_prev"] = -1
    rec["plate_t"] = -np.inf
    rec["plate_n"] = -1
    ncell = ncx * ncx * ncz
    st = State(**{f: rec[f][:N] for f in PARTICLE_FIELDS}, ev_t=np.full(M, np.inf),
               coll_t=rec["coll_t"], cross_t=rec["cross_t"], cross_face=rec["cross_face"],
               ev_type=rec["ev_type"], ev_partner=rec["ev_partner"], ev_pcount=rec["ev_pcount"],
               tree=np.full(engine.tree_size(M), -1, dtype=ix), tree_t=np.full(engine.tree_size(M), np.inf),
               cell_head=np.full(ncell, -1, dtype=ix), cell_occ=np.zeros(ncell // 64 + 1, dtype=np.uint64),
               P=P, I=I, C=np.zeros(engine.NC, dtype=np.int64))
    # The kernels' views span at least two records: a (1, 3) or (1,) view counts as C-contiguous,
    # which would make Numba compile every kernel a second time (~15 s) for N = 1. At N = 1 the
    # second record is the sampler's slot, never read as a particle (loops stop at I[I_N]).
    st.kv = {f: rec[f][:max(N, 2)] for f in PARTICLE_FIELDS}
    k = st._k
    for i in range(N):
        c = engine.cell_of_position(pos[i, 0], pos[i, 1], pos[i, 2], P, I)
        engine.cell_insert(i, c, k("cell_of"), st.cell_head, k("cell_next"), k("cell_prev"), st.cell_occ)
    st.ev_t[N] = P[engine.P_T0S] + I[engine.I_KS] * P[engine.P_DT]
    engine.predict_all(0.0, *st.predict_args())
    return st


def rebase(st: State, ph: Physics):
    """Shift all clocks back by whole plate periods (all of the elapsed time if undriven)."""
    t = st.now
    if st.I[engine.I_DRIVE] != engine.DRIVE_STATIC:
        per = 1.0 / ph.f
        shift = math.floor(t / per) * per
    else:
        shift = math.floor(t)
    if shift > 0:
        k = st._k
        engine.rebase(shift, k("tp"), k("tlast"), st.ev_t, st.coll_t, st.cross_t, k("plate_t"), st.tree_t, st.P)
        st.t_offset += shift


SAMPLES_MIN = 4096     # adaptive sampling never takes fewer samples than this over t_sample


TRACE_PER_DECADE = 16   # theta's error is evaluated at batches spaced this finely in log(batches)
EVAL_GAP = 32           # ... and near the target at most every 1/32 of the batches done: one costs
                        # about as much CPU as a batch of sampling (Fig. 1a: 50 ms, a pass over all
                        # samples), and a stop comes at most 3 % later (1.5 % more precise than needed)


def next_evaluation(nb: int, rel: float, target: float, nb_min: int = 0) -> int:
    """The batch after which theta's error is next evaluated: log-spaced (the error trace), sooner
    when a target error could be reached (the error falls as 1/sqrt(batches)) but not before
    batch ``nb_min`` (the first past min_t_sample) nor sooner than nb / EVAL_GAP batches on, and
    at MIN_BATCHES, the first batch that may stop on target."""
    nxt = max(nb + 1, int(math.ceil(nb * 10.0 ** (1.0 / TRACE_PER_DECADE))))
    if target > 0 and math.isfinite(rel) and rel > 0:
        nxt = min(nxt, max(nb + max(1, nb // EVAL_GAP), int(0.9 * nb * (rel / target) ** 2), nb_min))
    if nb < MIN_BATCHES:
        nxt = min(nxt, MIN_BATCHES)
    return nxt


def set_sample_interval(st: State, dt: float, sub: int = 1):
    """Sample ticks every dt from the last tick on (the next at last + dt), a row of S every
    ``sub`` ticks. Call it between rows (as after any advance_samples)."""
    last = st.P[engine.P_T0S] + (st.I[engine.I_KS] - 1) * st.P[engine.P_DT]
    st.P[engine.P_T0S], st.P[engine.P_DT], st.I[engine.I_KS] = last, dt, 1
    st.I[engine.I_SUB], st.I[engine.I_SUBK] = sub, 0
    st.ev_t[st.N] = last + dt
    engine.tree_update(st.N, st.ev_t, st.tree, st.tree_t, st.I[engine.I_M])


def sampling_stride(S, dt, ctrl: RunControl, diag: Diagnostics, n_particles: int, collisions: float, t: float):
    """Sampling strides from warm-up samples ``S`` (every dt, over t s, with ``collisions`` particle
    collisions counted in it; pairs count twice): S's rows every m dt, and k profile and histogram
    ticks per row (every m dt / k, at least dt apart).

    theta, T_xy and T_z are needed only every tau_fraction x their correlation time tau, the 1/e
    decay time of their autocorrelation (stats.decay_time), the smallest of the three: sampling an
    exponentially correlated series every Delta costs coth(Delta / 2 tau) Delta / 2 tau - 1 of the
    variance, 0.5 % at Delta = tau / 4. Profiles and histograms resample a particle only once it
    has collided, so their ticks are at most tau_fraction x a particle's mean time between
    collisions apart. theta's tau, when the warm-up is too short to resolve its decay, is the lower
    bound stats.decay_time gives then. Returns (m, k, tau, collision interval, whether theta's tau
    was measured rather than bounded)."""
    nan = math.nan
    if ctrl.tau_fraction <= 0 or S.shape[0] < 64:
        return 1, 1, nan, nan, False
    txy, tz = _txy_tz(S)
    r = txy.mean() / tz.mean()

    def tau_of(x):                                  # None: not resolved by the warm-up (or constant)
        k = stats.decay_time(x)
        return None if k is None else k * dt

    lags, measured = stats.decay_lags((txy - r * tz) / tz.mean())   # unresolved: a lower bound
    if lags is None:
        return 1, 1, nan, nan, False                # a constant series: keep dt
    tau_theta = lags * dt
    # a T whose decay the warm-up does not resolve has the longer tau and sets no bound
    tau = min([tau_theta] + [t for t in (tau_of(txy / txy.mean()), tau_of(tz / tz.mean())) if t is not None])
    m = max(1, int(min(ctrl.tau_fraction * tau, ctrl.t_sample / SAMPLES_MIN) // dt))
    t_coll = n_particles * t / collisions if collisions > 0 else math.inf
    k = 1
    if diag.profiles or diag.hist:
        k = max(1, min(m, math.ceil(m * dt / (ctrl.tau_fraction * t_coll))))    # no collision: 1 tick
    return m, k, tau, t_coll, measured


def _buffers(st: State, n: int, S, prof, hist):
    """The sample, profile and histogram accumulators for n samples: the given ones, else zeros."""
    if S is None:
        S = np.zeros((n, engine.NS))
    if prof is None:
        prof = np.zeros((int(st.I[engine.I_NZB]), engine.NPR))
    if hist is None:
        hist = np.zeros((3, int(st.I[engine.I_NHB]) + 2))
    return S, prof, hist


def advance_samples(st: State, n: int, S=None, prof=None, hist=None):
    """Run the event loop until n more samples are taken. Returns (S, prof, hist, cpu seconds)."""
    S, prof, hist = _buffers(st, n, S, prof, hist)
    c0 = time.process_time()
    engine.run_events(n, *st.arrays(), S, st.acc, prof, hist, NO_EVENT_LIMIT)
    return S, prof, hist, time.process_time() - c0


def advance_events(st: State, n: int, max_events: int, S, prof, hist):
    """Like advance_samples, but stops after max_events events; returns (samples taken, CPU s)."""
    c0 = time.process_time()
    k = engine.run_events(n, *st.arrays(), S, st.acc, prof, hist, max_events)
    return int(k), time.process_time() - c0


# ---- JIT: compile once, under a lock, so concurrent jobs never race on numba's cache --------
@contextlib.contextmanager
def _file_lock(path):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def warm_jit():
    """Compile (or load from the on-disk cache) every kernel, under an exclusive file lock.

    The lock lives next to numba's cache (NUMBA_CACHE_DIR, else the package's __pycache__), so
    two processes starting at once compile one after the other and the second loads the cache.
    """
    cache_dir = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(os.path.dirname(engine.__file__), "__pycache__")
    with _file_lock(os.path.join(cache_dir, "granular-jit.lock")):
        for drive, boundary in (("sine", "box"), ("triangle", "box"), ("static", "periodic")):
            if boundary == "box":
                ph = Physics(N=4, drive=drive, a=1e-3 if drive != "static" else 0.0)
            else:
                ph = Physics(N=8, L=1.0, r_p=0.1, drive="static", a=0.0, g=0.0, boundary="periodic")
            st = make_state(ph, RunControl(dt_sample=1e-3, t_sample=1e-2), Diagnostics(hist=True))
            advance_samples(st, 2)
            set_sample_interval(st, 2e-3)          # compiles tree_update for calls from Python
            advance_samples(st, 1)


# ---- results -------------------------------------------------------------------------------
def runaway(e, factor=RUNAWAY_FACTOR):
    """True if the series ``e`` (kinetic energy per particle, sampled in time) grows without
    settling: its last quarter's mean exceeds ``factor`` times its first quarter's and each
    quarter exceeds the one before (a steady state fluctuates; a heated, undamped gas climbs)."""
    n = e.size // 4
    if n < 2:
        return False
    q = [float(e[k * n:(k + 1) * n].mean()) for k in range(4)]
    return q[3] > factor * q[0] and q[0] < q[1] < q[2] < q[3]


def _budget(S, dt):
    """Mean rate and blocking error of each energy flux from the per-interval series."""
    out = {}
    for name, col in (("Q_in", engine.S_EIN), ("Q_pp", engine.S_EPP), ("Q_w", engine.S_EW), ("Q_z", engine.S_EZ)):
        q = S[:, col] / dt
        out[name] = float(q.mean())
        out[name + "_err"] = stats.blocking_error(q)[0]
    # The plate's input is strongly anti-correlated in time (a hot spell at the plate is paid back
    # later), which blocking over-estimates. Energy is booked exactly, so over the sample
    # Q_in = Q_pp + Q_w + (E_end - E_start)/t: the error of Q_in is that of Q_pp + Q_w (the energy
    # difference term is bounded and falls as 1/t).
    out["Q_in_err"] = stats.blocking_error((S[:, engine.S_EPP] + S[:, engine.S_EW]) / dt)[0]
    return out


def _fluxes(S, dt):
    """Per-flux MD measurements (whole system, m = 1) from the per-interval series: collision rates
    with their blocking errors, and per-collision means as ratios of interval sums (ratio_error)."""
    out = {}
    for name, col in (("nu_plate", engine.S_NPL), ("nu_wall", engine.S_NW), ("nu_pp", engine.S_NPP)):
        x = S[:, col] / dt
        out[name] = float(x.mean())
        out[name + "_err"] = stats.blocking_error(x)[0]
    for name, num, den in (("dE_plate", engine.S_EIN, engine.S_NPL), ("dp_plate", engine.S_DPPL, engine.S_NPL),
                           ("dE_wall", engine.S_EW, engine.S_NW)):
        if S[:, den].sum() > 0:
            out[name], out[name + "_err"], _ = stats.ratio_error(S[:, num], S[:, den])
        else:                                       # no such collision: no per-collision mean
            out[name], out[name + "_err"] = math.nan, math.nan
    return out


def run_checks(st: State, warm_C=None) -> dict:
    """The engine's correctness counters, which must stay at round-off / zero: ``plate_snap_max``
    [m], the signed plate gap of largest |value| met at a plate event since the state was made,
    and ``n_plate_search_cap``, the sine-plate searches stopped by their iteration cap (st.C's,
    plus ``warm_C``'s when simulate has cleared C after the warm-up)."""
    cap = int(st.C[engine.C_PLATE_CAP]) + (int(warm_C[engine.C_PLATE_CAP]) if warm_C is not None else 0)
    return {"plate_snap_max": float(st.acc[engine.A_SNAP]), "n_plate_search_cap": cap}


def _theta(S):
    return stats.ratio_error(*_txy_tz(S))


def _txy_tz(S):
    """T_xy and T_z per sample, as contiguous arrays (a column of S is strided: reading it costs
    as much as reading all of S)."""
    return 0.5 * (S[:, engine.S_TX] + S[:, engine.S_TY]), np.ascontiguousarray(S[:, engine.S_TZ])


def simulate(ph: Physics, ctrl: RunControl, diag: Diagnostics, log=None, frame=False):
    """Run one simulation and return its results as an xarray.Dataset (see granular.io), or with
    ``frame`` as the granular.io.Frame it is built from (what the simulate job writes)."""
    log = log or (lambda msg: None)
    c_jit = time.process_time()
    warm_jit()
    c_jit = time.process_time() - c_jit
    wall0 = time.time()
    c_setup = time.process_time()
    st = make_state(ph, ctrl, diag, T0=ctrl.T0 or None)
    c_setup = time.process_time() - c_setup
    dt = ctrl.dt_sample
    budget = ctrl.max_cpu_s if ctrl.max_cpu_s > 0 else math.inf   # warm-up + sampling
    # -- warm-up (discarded; its second half measures the correlation time) --
    n_warm = int(math.ceil(ctrl.t_warmup / dt))
    done = 0
    cpu_warm = 0.0
    chunk = max(1, int(round(1.0 / dt)))             # rebase clocks every simulated second
    S_warm = np.zeros((n_warm if ctrl.tau_fraction > 0 else 0, engine.NS))
    C_half = None
    layered = ph.boundary == "box" and st.I[engine.I_NCX] == 1 and ctrl.cell_width <= 0 and ph.N > 1
    snaps = []                                      # layer_snapshot's, for layer_height
    while done < n_warm and cpu_warm < budget:
        m = min(n_warm - done, chunk)
        if C_half is None and done >= n_warm // 2:
            C_half, done_half = st.C.copy(), done
        k, c = advance_budgeted(st, m, budget - cpu_warm, S=S_warm[done:done + m] if S_warm.size else None)
        rebase(st, ph)
        cpu_warm += c
        done += k
        if layered and C_half is not None:
            snaps.append(layer_snapshot(st))
    warmup_complete = done >= n_warm
    if not warmup_complete:
        log(f"warm-up stopped by max_cpu_s after {done * dt:.4g} of {ctrl.t_warmup:g} s")
    stride, ticks, tau, t_coll, tau_ok = 1, 1, math.nan, math.nan, False
    if S_warm.size and warmup_complete and C_half is not None:
        half = S_warm[n_warm // 2:done]
        coll = float(2 * (st.C[engine.C_PP] - C_half[engine.C_PP]) + (st.C[engine.C_WALL] - C_half[engine.C_WALL])
                     + (st.C[engine.C_PLATE] - C_half[engine.C_PLATE]))
        stride, ticks, tau, t_coll, tau_ok = sampling_stride(half, dt, ctrl, diag, ph.N, coll, half.shape[0] * dt)
        if stride > 1:
            dt = stride * ctrl.dt_sample
            set_sample_interval(st, dt / ticks, ticks)
        log(f"sampling every {dt:.4g} s, profiles every {dt / ticks:.4g} s (the shortest correlation "
            f"time of theta, T_xy, T_z in the warm-up {'' if tau_ok else 'at least '}{tau:.3g} s, a particle's time "
            f"between collisions {t_coll:.3g} s)")
    layer_gain = 1.0
    if layered and snaps and warmup_complete:
        rates = layer_rates(st.C - C_half, (done - done_half) * ctrl.dt_sample, ticks / dt)
        wz, layer_gain = layer_height(snaps, st.P[engine.P_WZ], int(st.I[engine.I_NCZ]), 2 * ph.r_p, rates)
        if wz != st.P[engine.P_WZ]:
            relayout(st, wz)
            log(f"cell layers of {1e3 * wz:.3g} mm (modelled {layer_gain:.2f} times cheaper than the box's width)")
    warm_C = st.C.copy()
    st.C[:] = 0
    E_start = _energy(st)
    # -- sampling in batches --
    n_total = max(1, int(round(ctrl.t_sample / dt)))
    spb = max(1, n_total // N_BATCHES)
    nb_max = max(1, n_total // spb)
    S_all = np.zeros((nb_max * spb, engine.NS))
    txy_all, tz_all = np.zeros(nb_max * spb), np.zeros(nb_max * spb)    # theta's series, filled per batch
    profs = []
    batch_ticks = []                # profile ticks per batch (`ticks` per row)
    hist = np.zeros((3, diag.hist_bins + 2))
    cpu = cpu_warm
    trace = []
    stop_reason = "t_sample"
    last_log = time.time()
    n_done = 0
    c_loop = time.process_time()
    next_eval = 1
    nb_min = math.ceil(ctrl.min_t_sample / (spb * dt) - 1e-9)     # batches before a target stop may count
    for b in range(nb_max):
        prof = np.zeros((int(st.I[engine.I_NZB]), engine.NPR))
        ks0 = int(st.I[engine.I_KS])
        # the first batch takes at least one sample, even when the warm-up used up the budget
        # (such a run is flagged: warmup_complete = 0, steady_state = 0)
        k, c = advance_budgeted(st, spb, max(budget - cpu, 0.0), S=S_all[n_done:n_done + spb], prof=prof,
                                hist=hist, at_least=1 if b == 0 else 0)
        rebase(st, ph)
        cpu += c
        txy_all[n_done:n_done + k], tz_all[n_done:n_done + k] = _txy_tz(S_all[n_done:n_done + k])
        n_done += k
        nb = b + 1
        batch_ticks.append(int(st.I[engine.I_KS]) - ks0)
        if diag.profiles:
            profs.append(prof)
        out_of_budget = k < spb or cpu >= budget
        if nb < next_eval and not out_of_budget and nb < nb_max:
            continue                  # theta's error costs O(samples): evaluated on a schedule
        th, th_err, plateau = stats.ratio_error(txy_all[:n_done], tz_all[:n_done]) if n_done >= 8 \
            else (math.nan, math.nan, False)
        rel = abs(th_err / th) if th else math.nan
        trace.append((n_done * dt, cpu - cpu_warm, rel, th, float(plateau)))
        next_eval = next_evaluation(nb, rel, ctrl.target_rel_err, nb_min)
        if ctrl.progress_s and time.time() - last_log > ctrl.progress_s:
            last_log = time.time()
            frac = nb / nb_max
            eta = (time.time() - wall0) * (1 - frac) / max(frac, 1e-12)
            ncol = int(st.C[engine.C_PP] + st.C[engine.C_WALL] + st.C[engine.C_PLATE])
            log(f"t_sim={n_done * dt:.4g} s ({100 * frac:.1f}% of t_sample), ETA {eta:.0f} s, "
                f"theta={th:.5f}+-{th_err:.1e}, {ncol / max(cpu - cpu_warm, 1e-9):.3g} coll/s")
        if out_of_budget:
            stop_reason = "max_cpu_s"
            break
        if ctrl.target_rel_err > 0 and nb >= MIN_BATCHES and n_done * dt >= ctrl.min_t_sample \
                and plateau and rel < ctrl.target_rel_err:     # only trust an error with a plateau
            stop_reason = "target"
            break
        if nb >= MIN_BATCHES and runaway(S_all[:n_done, engine.S_TZ] + S_all[:n_done, engine.S_TX]):
            stop_reason = "no_steady_state"
            log("stopping: the kinetic energy keeps growing (no steady state, e.g. no dissipation)")
            break
    c_loop = time.process_time() - c_loop
    S_all = S_all[:n_done]
    t_s = S_all.shape[0] * dt
    wall = time.time() - wall0
    c_analysis = time.process_time()
    ds = _dataset(ph, ctrl, diag, st, S_all, profs, np.array(batch_ticks), hist, t_s, cpu - cpu_warm, wall,
                  trace, stop_reason, E_start, warm_C, dt)
    c_analysis = time.process_time() - c_analysis
    ds.attrs.update(cell_height_m=float(st.P[engine.P_WZ]), cell_layer_gain_modelled=float(layer_gain))
    ds.attrs.update(dt_sample_used=float(dt), sample_stride=int(stride), dt_profile_used=float(dt / ticks),
                    tau_warmup_s=float(tau),
                    tau_theta_measured=int(tau_ok), collision_interval_warmup_s=float(t_coll))
    # where the CPU time of the run went (the job's start, imports and writing: scripts/simulate.py)
    ds.attrs.update(cost_jit_cpu_s=float(c_jit), cost_setup_cpu_s=float(c_setup),
                    cost_warmup_cpu_s=float(cpu_warm), cost_event_loop_cpu_s=float(cpu - cpu_warm),
                    cost_batch_analysis_cpu_s=float(max(c_loop - (cpu - cpu_warm), 0.0)),
                    cost_analysis_cpu_s=float(c_analysis))
    ds.attrs["cpu_time_warmup_s"] = float(cpu_warm)
    ds.attrs["warmup_complete"] = int(warmup_complete)
    if not warmup_complete:
        ds.attrs["steady_state"] = 0
    return ds if frame else ds.to_xarray()


def advance_budgeted(st: State, n: int, cpu_left: float, S=None, prof=None, hist=None, at_least=0):
    """Advance up to n samples in calls of about CALL_CPU_S CPU seconds each, stopping once
    ``cpu_left`` is used up (after at least ``at_least`` samples). Returns (samples done, CPU s).

    A call's cost is unknown in advance (the event rate can diverge, e.g. on a weakly shaken
    plate), so the first call takes one sample and later ones are sized from the measured cost."""
    S, prof, hist = _buffers(st, n, S, prof, hist)
    done, used, m, max_ev = 0, 0.0, 1, 20_000
    while done < n and (used < cpu_left or done < at_least):
        m = max(1, min(m, n - done))
        ev0 = int(st.C[engine.C_EVENTS])
        k, c = advance_events(st, m, max_ev, S[done:done + m], prof, hist)
        used += c
        done += k
        ev_rate = max((int(st.C[engine.C_EVENTS]) - ev0) / max(c, 1e-6), 1e3)
        max_ev = int(max(ev_rate * CALL_CPU_S, 1000))        # events per call ~ CALL_CPU_S
        if k > 0:
            m = int(min(CALL_CPU_S / max(c / k, 1e-9), 2 * m + 1))
    return done, used


def _energy(st: State) -> float:
    """Total kinetic + potential energy now (all particles moved to the current time)."""
    st.synchronise()
    g = st.P[engine.P_G]
    return float(0.5 * (st.vel ** 2).sum() + g * st.pos[:, 2].sum())


def _dataset(ph, ctrl, diag, st, S, profs, batch_ticks, hist, t_s, cpu, wall, trace, stop_reason, E_start,
             warm_C, dt):
    data = {}
    th, th_err, th_plateau = _theta(S)
    data["theta"] = th
    data["theta_err"] = th_err
    for name, col in (("T_x_mean", engine.S_TX), ("T_y_mean", engine.S_TY), ("T_z_mean", engine.S_TZ)):
        data[name] = float(S[:, col].mean())
        data[name + "_err"] = stats.blocking_error(S[:, col])[0]
    txy = 0.5 * (S[:, engine.S_TX] + S[:, engine.S_TY])
    data["T_xy_mean"] = float(txy.mean())
    data["T_xy_mean_err"] = stats.blocking_error(txy)[0]
    attrs = {}
    if diag.budget:
        data.update(_budget(S, dt))
        data.update(_fluxes(S, dt))
        dEdt = (S[-1, engine.S_ETOT] - E_start) / t_s
        data["dEdt"] = float(dEdt)
        data["dEdt_err"] = math.nan
        residual = data["Q_in"] - data["Q_pp"] - data["Q_w"] - dEdt
        scale = max(abs(data["Q_in"]), 1e-300)
        attrs["budget_residual_rel"] = float(residual / scale)   # exact bookkeeping: round-off only
        attrs["budget_imbalance_sigma"] = float(
            (data["Q_in"] - data["Q_pp"] - data["Q_w"])
            / max(math.hypot(data["Q_in_err"], data["Q_pp_err"], data["Q_w_err"]), 1e-300))
    ds = Frame(data)
    if diag.profiles and profs:
        pr = np.stack(profs)                        # (batch, z, column)
        nb = pr.shape[0]
        z = diag.z_min + (np.arange(diag.n_zbins) + 0.5) * diag.dz
        ds = ds.assign_coords(z=z)
        nsb = batch_ticks[:nb].astype(float)[:, None]          # profile ticks per batch (last may be short)
        # n(z) = counts / (samples L^2 dz), with its batch-means error
        m, e = stats.batch_ratio(pr[:, :, engine.PR_N], np.broadcast_to(nsb * ph.L ** 2 * diag.dz, pr.shape[:2]))
        ds["n"] = ("z", m)
        ds["n_err"] = ("z", e)
        for name, col, cnt in (("T_x", engine.PR_VX2, engine.PR_N), ("T_y", engine.PR_VY2, engine.PR_N),
                               ("T_z", engine.PR_VZ2, engine.PR_N), ("T_x_down", engine.PR_VX2D, engine.PR_ND),
                               ("T_y_down", engine.PR_VY2D, engine.PR_ND), ("T_z_down", engine.PR_VZ2D, engine.PR_ND)):
            R, Re = stats.batch_ratio(pr[:, :, col], pr[:, :, cnt])
            ds[name] = ("z", R)
            ds[name + "_err"] = ("z", Re)
        ds["counts"] = ("z", pr[:, :, engine.PR_N].sum(axis=0))
        ds["counts"].attrs.update(units="1", long_name="particle-samples in the bin")
        attrs["sigma_max"] = float((4.0 / 3.0) * math.pi * ph.r_p ** 3 * np.nanmax(m))
    if diag.hist:
        nhb = diag.hist_bins
        v = -diag.hist_v_max + (np.arange(nhb) + 0.5) * (2 * diag.hist_v_max / nhb)
        ds = ds.assign_coords(v=v)
        wv = 2 * diag.hist_v_max / nhb
        for q, name in enumerate(("hist_v_x", "hist_v_y", "hist_v_z")):
            tot = hist[q].sum()
            ds[name] = ("v", hist[q, :nhb] / (tot * wv) if tot > 0 else np.full(nhb, np.nan))
        attrs["hist_samples"] = float(hist[0].sum())
        attrs["hist_outside"] = float(hist[0, nhb:].sum() + hist[1, nhb:].sum() + hist[2, nhb:].sum())
    tr = np.array(trace) if trace else np.zeros((0, 5))
    ds["trace_sim_time"] = ("trace", tr[:, 0])
    ds["trace_cpu_time"] = ("trace", tr[:, 1])
    ds["trace_theta_rel_err"] = ("trace", tr[:, 2])
    ds["trace_theta"] = ("trace", tr[:, 3])
    ds["trace_theta_plateau"] = ("trace", tr[:, 4].astype(np.int8))   # 1: the error had a plateau (may stop)
    # steady-state evidence: theta over the two halves of the sample
    h = S.shape[0] // 2
    if h >= 8:
        a1, e1, _ = _theta(S[:h])
        a2, e2, _ = _theta(S[h:])
        attrs["steady_theta_halves_sigma"] = float(abs(a1 - a2) / math.hypot(e1, e2)) if e1 and e2 else math.nan
        tz1 = S[:h, engine.S_TZ].mean()
        tz2 = S[h:, engine.S_TZ].mean()
        ez = math.hypot(stats.blocking_error(S[:h, engine.S_TZ])[0], stats.blocking_error(S[h:, engine.S_TZ])[0])
        attrs["steady_Tz_halves_sigma"] = float(abs(tz1 - tz2) / ez) if ez else math.nan
        attrs["steady_state"] = bool(attrs["steady_theta_halves_sigma"] < 4 and attrs["steady_Tz_halves_sigma"] < 4
                                     and stop_reason != "no_steady_state")
    else:
        attrs["steady_state"] = False
    C = st.C
    attrs.update(ph.as_dict())
    attrs.update({k: v for k, v in ctrl.__dict__.items()})
    attrs.update({("diag_" + k): v for k, v in diag.__dict__.items()})
    attrs.update(
        n_collisions=int(C[engine.C_PP] + C[engine.C_WALL] + C[engine.C_PLATE]),
        n_collisions_pp=int(C[engine.C_PP]), n_collisions_wall=int(C[engine.C_WALL]),
        n_collisions_plate=int(C[engine.C_PLATE]), n_events=int(C[engine.C_EVENTS]),
        n_cell_crossings=int(C[engine.C_CELL]), n_invalid_events=int(C[engine.C_INVALID]),
        n_guard=int(C[engine.C_GUARD_TC] + C[engine.C_GUARD_STICK]), n_guard_tc=int(C[engine.C_GUARD_TC]),
        n_guard_stick=int(C[engine.C_GUARD_STICK]), n_plate_fix=int(C[engine.C_PLATE_FIX]),
        plate_iterations=int(C[engine.C_PLATE_ITER]), n_samples=int(S.shape[0]),
        **run_checks(st, warm_C),                  # over warm-up and sampling
        n_collisions_warmup=int(warm_C[engine.C_PP] + warm_C[engine.C_WALL] + warm_C[engine.C_PLATE]),
        n_guard_warmup=int(warm_C[engine.C_GUARD_TC] + warm_C[engine.C_GUARD_STICK]),
        sim_time_s=float(t_s), wall_time_s=float(wall), cpu_time_s=float(cpu),
        stop_reason=stop_reason, theta_err_plateau=bool(th_plateau),
        cells=f"{int(st.I[engine.I_NCX])}x{int(st.I[engine.I_NCX])}x{int(st.I[engine.I_NCZ])}",
    )
    attrs.update(provenance())
    ds.attrs = attrs
    return ds
