"""Side-by-side benchmark of toy (a) cells and toy (b) neighbour lists in one process.
Usage: NUMBA_CACHE_DIR=... taskset -c 0 python bench.py N M K out.json
M collisions per stretch, K (a,b) pairs per (phi, delta) in the order a b b a a b b a ..."""
import sys, time, json, numpy as np
from common import fcc_start, min_distance, heap_check
from toy_cells import CellSim
from toy_nlist import NlistSim

N = int(sys.argv[1]); M = int(sys.argv[2]); K = int(sys.argv[3]); out = sys.argv[4]
PACKED = len(sys.argv) > 5 and sys.argv[5] == 'packed'   # record layout for r, v, t (both toys)
PHIS = (0.1, 0.3)
DELTAS = (0.1, 0.2, 0.3, 0.5, 0.8, 1.2, 1.6)
if len(sys.argv) > 6:
    DELTAS = tuple(float(x) for x in sys.argv[6].split(','))


def stretch(sim):
    c0 = sim.cnt.copy()
    t0 = time.process_time()
    sim.run(M)
    dt = time.process_time() - t0
    sim.sync()
    return M / dt, sim.cnt - c0


def lam(phi):
    n = 6 * phi / np.pi
    chi = (1 - phi / 2) / (1 - phi) ** 3
    return 1 / (np.sqrt(2) * np.pi * n * chi)


def summary(cnt, kind):
    c = cnt.astype(float)
    d = dict(ev_per_coll=(c[0] + c[1] + c[2]) / c[0], other_per_coll=c[1] / c[0],
             stale_per_coll=c[2] / c[0], tests_per_coll=c[3] / c[0])
    if kind == 'b':
        d['build_tests_per_coll'] = c[4] / c[0]
    else:
        d['full27_on_cross_per_coll'] = c[4] / c[0]
    return d


def checks(sim, e0):
    d = dict(dE=float(abs((sim.v ** 2).sum() / e0 - 1)), mind=float(min_distance(sim.r, sim.L)),
             heap=bool(heap_check(sim.heap, sim.hpos, sim.tev, sim.N)),
             omega=float(2 * sim.cnt[0] / (sim.N * max(sim.time_total, 1e-300))))
    if isinstance(sim, NlistSim):
        d['shell_viol'] = float(sim.shell_violation())
    return d


res = []
for phi in PHIS:
    L, r, v = fcc_start(N, phi, 7)
    e0 = (v ** 2).sum()
    A = CellSim(L, r, v, scan9=True, packed=PACKED)
    A.run(10 * N // 2); A.sync()                     # melt: 10 collisions per particle
    A.reset_counters(); A.time_total = 0.0
    # (a) scan27 variant, event counts only (for comparison with the production engine)
    A27 = CellSim(L, A.r, A.v, scan9=False, packed=PACKED); A27.run(2 * N // 2); A27.sync(); A27.reset_counters()
    A27.run(M); A27.sync()
    a27 = summary(A27.cnt, 'a')
    print(f"phi={phi} N={N} L={L:.3f} (a) w={A.w:.4f} scan27 variant: {a27}", flush=True)
    for delta in DELTAS:
        B = NlistSim(L, A.r, A.v, delta, packed=PACKED)
        B.run(4 * N // 2); B.sync()                  # relax shell offsets: 4 coll/particle
        B.reset_counters(); B.time_total = 0.0
        ca = np.zeros(10, np.int64); cb = np.zeros(10, np.int64)
        A.time_total = 0.0; A.reset_counters()
        ratios, ra, rb, ll = [], [], [], []
        for k in range(K):
            order = 'ab' if k % 2 == 0 else 'ba'
            rr = {}
            for s in order:
                rate, dc = stretch(A if s == 'a' else B)
                rr[s] = rate
                (ca if s == 'a' else cb)[:] += dc
            ratios.append(rr['b'] / rr['a']); ra.append(rr['a']); rb.append(rr['b'])
            ll.append(B.list_length())
        A.cnt[:] = ca; B.cnt[:] = cb
        sa, sb = summary(ca, 'a'), summary(cb, 'b')
        chk_a, chk_b = checks(A, e0), checks(B, e0)
        lm = lam(phi)
        row = dict(phi=phi, N=N, delta=delta, packed=PACKED, a=sa, b=sb, rate_a_med=float(np.median(ra)),
                   rate_b_med=float(np.median(rb)), ratio_med=float(np.median(ratios)),
                   ratio_min=float(min(ratios)), ratio_max=float(max(ratios)),
                   ratios=[float(x) for x in ratios],
                   list_len=float(np.mean(ll)), list_len_a=float(A.list_length() - 1),
                   rebuild_pred_straight=4 * lm / delta, cross_pred_straight=3 * lm / A.w,
                   check_a=chk_a, check_b=chk_b)
        res.append(row)
        print(f"phi={phi} d={delta}: a ev/c={sa['ev_per_coll']:.3f} (x {sa['other_per_coll']:.3f}"
              f" st {sa['stale_per_coll']:.3f}) tests/c={sa['tests_per_coll']:.1f} | b ev/c="
              f"{sb['ev_per_coll']:.3f} (rb {sb['other_per_coll']:.3f} pred {4*lm/delta:.3f}, st "
              f"{sb['stale_per_coll']:.3f}) tests/c={sb['tests_per_coll']:.1f} build/c="
              f"{sb['build_tests_per_coll']:.1f} list={np.mean(ll):.2f} | rate a={np.median(ra):.3g}"
              f" b={np.median(rb):.3g} b/a med={np.median(ratios):.3f} [{min(ratios):.3f},"
              f"{max(ratios):.3f}] | chk a {chk_a} b {chk_b}", flush=True)
        json.dump(res, open(out, 'w'), indent=1)
