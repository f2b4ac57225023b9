"""The checks must be able to fail: (1) list cut-off too small (1 + delta/2 instead of 1 + delta);
(2) rebuild radius too large (shell delta instead of delta/2).  Both are wrong schemes and should
produce overlaps (min distance < 1)."""
import numpy as np
from common import fcc_start, min_distance
from toy_nlist import NlistSim
for phi in (0.1, 0.3):
    L, r, v = fcc_start(4000, phi, 1)
    s = NlistSim(L, r, v, 0.3); s.rc2 = (1 + 0.15) ** 2
    s.run(20 * 2000); s.sync(); print("phi", phi, "cut-off 1+delta/2: min dist", min_distance(s.r, L))
    s = NlistSim(L, r, v, 0.3); s.half = 0.3
    s.run(20 * 2000); s.sync(); print("phi", phi, "shell radius delta: min dist", min_distance(s.r, L))
