"""Checks for both toys: energy, overlaps, Enskog collision rate, heap and list integrity."""
import sys, time, numpy as np
from common import fcc_start, min_distance, heap_check
from toy_cells import CellSim
from toy_nlist import NlistSim, check_lists

def enskog(phi):
    n = 6 * phi / np.pi
    chi = (1 - phi / 2) / (1 - phi) ** 3
    return 4 * np.sqrt(np.pi) * n * chi

def check(sim, phi, melt, meas, nblock=10):
    N = sim.N
    e0 = (sim.v ** 2).sum()
    sim.run(melt * N // 2); sim.sync()
    rates = []
    for b in range(nblock):
        sim.run(meas * N // 2 // nblock)
        tsim = sim.t
        sim.sync()
        rates.append(2 * (meas * N // 2 // nblock) / (N * tsim))
    rates = np.array(rates)
    e1 = (sim.v ** 2).sum()
    md = min_distance(sim.r, sim.L)
    hp = heap_check(sim.heap, sim.hpos, sim.tev, N)
    om = enskog(phi)
    out = dict(dE=abs(e1 / e0 - 1), mind=md, heap=hp, omega=rates.mean(),
               omega_err=rates.std(ddof=1) / np.sqrt(nblock), enskog=om,
               dev=rates.mean() / om - 1, T=e1 / (3 * N))
    if isinstance(sim, NlistSim):
        out['shell_viol'] = sim.shell_violation()
        if N <= 4000:
            out['list_bad'] = check_lists(sim.R, sim.L, sim.rc2, sim.nbr, sim.nnb)
    return out

if __name__ == "__main__":
    N = int(sys.argv[1]); meas = int(sys.argv[2])
    for phi in (0.1, 0.3):
        L, r, v = fcc_start(N, phi, 1)
        sims = [("a scan9", CellSim(L, r, v, True)), ("a scan27", CellSim(L, r, v, False))]
        sims += [("b d=%.1f" % d, NlistSim(L, r, v, d)) for d in (0.1, 0.3, 0.8)]
        for name, s in sims:
            t0 = time.time()
            o = check(s, phi, 10, meas)
            ok = o['dE'] < 1e-10 and o['mind'] >= 1 - 1e-9 and o['heap']
            print(f"phi={phi} {name:9s} " + " ".join(
                f"{k}={val:.6g}" if isinstance(val, float) else f"{k}={val}" for k, val in o.items())
                + f" PASS={ok} ({time.time()-t0:.1f}s)", flush=True)
