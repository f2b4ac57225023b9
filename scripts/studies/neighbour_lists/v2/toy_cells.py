"""Toy EDMD (a): unit cell lists with crossing events.
Cells of width w = L / floor(L) >= 1.  One event per particle = earliest of (best pair contact
found in the 27 cells around it, next cell-face crossing), kept in the shared binary heap.
The best pair candidate is also kept apart (ptime/ppart/pcnt), so that a crossing only scans the
9 cells that became adjacent (as the production engine does), even if the kept candidate went
stale meanwhile (scan9=False: every crossing rescans all 27).  Pair events are invalidated lazily by
collision counters (a popped pair event whose partner collided since is a 'stale' event: the
particle is just re-predicted).  Exact: no approximation anywhere."""
import numpy as np
from numba import njit
from common import (INF, heap_update, heap_build, advance, pair_time, collide, tree_alloc)

CAP = 8    # cell capacity: one 64-byte line of int64; a cube of side < 1.15 holds at most 8
           # centres at mutual distance >= 1 (overflow is checked anyway)


@njit(cache=True)
def scan_cells(i, t, r, v, tl, cc, nc, cmem, ccnt, L, axis, sgn):
    """Best contact of i over the 27 cells around it (axis < 0) or over the 9 cells of the
    layer at offset sgn along axis (the ones that became adjacent after a crossing)."""
    best = INF
    bj = -1
    nt = 0
    cx = cc[i, 0]
    cy = cc[i, 1]
    cz = cc[i, 2]
    lo0 = -1; hi0 = 1; lo1 = -1; hi1 = 1; lo2 = -1; hi2 = 1
    if axis == 0:
        lo0 = sgn; hi0 = sgn
    elif axis == 1:
        lo1 = sgn; hi1 = sgn
    elif axis == 2:
        lo2 = sgn; hi2 = sgn
    for ox in range(lo0, hi0 + 1):
        x = cx + ox
        if x < 0:
            x += nc
        elif x >= nc:
            x -= nc
        for oy in range(lo1, hi1 + 1):
            y = cy + oy
            if y < 0:
                y += nc
            elif y >= nc:
                y -= nc
            for oz in range(lo2, hi2 + 1):
                z = cz + oz
                if z < 0:
                    z += nc
                elif z >= nc:
                    z -= nc
                c = (x * nc + y) * nc + z
                for s in range(ccnt[c]):
                    j = cmem[c, s]
                    if j != i:
                        nt += 1
                        tt = pair_time(r, v, tl, i, j, t, L)
                        if tt < best:
                            best = tt
                            bj = j
    return best, bj, nt


@njit(cache=True)
def cross_time(i, t, r, v, cc, w):
    best = INF
    code = -1
    for a in range(3):
        va = v[i, a]
        if va > 0.0:
            dt = ((cc[i, a] + 1) * w - r[i, a]) / va
            cd = 2 * a + 1
        elif va < 0.0:
            dt = (cc[i, a] * w - r[i, a]) / va
            cd = 2 * a
        else:
            continue
        if dt < best:
            best = dt
            code = cd
    if best < 0.0:
        best = 0.0
    return t + best, code


@njit(cache=True)
def set_event(i, heap, hpos, tev, epart, ecnt, edir, ptime, ppart, pcnt, tc, code, N):
    if ptime[i] < tc:
        tev[i] = ptime[i]
        epart[i] = ppart[i]
        ecnt[i] = pcnt[i]
    else:
        tev[i] = tc
        epart[i] = -1
        edir[i] = code
    heap_update(heap, hpos, tev, i, N)


@njit(cache=True)
def predict_full(i, t, r, v, tl, cc, nc, w, cmem, ccnt, L, ncoll,
                 heap, hpos, tev, epart, ecnt, edir, ptime, ppart, pcnt, N):
    best, bj, nt = scan_cells(i, t, r, v, tl, cc, nc, cmem, ccnt, L, -1, 0)
    ptime[i] = best
    ppart[i] = bj
    if bj >= 0:
        pcnt[i] = ncoll[bj]
    tc, code = cross_time(i, t, r, v, cc, w)
    set_event(i, heap, hpos, tev, epart, ecnt, edir, ptime, ppart, pcnt, tc, code, N)
    return nt


@njit(cache=True)
def run(ncoll_target, t, L, nc, w, r, v, tl, cc, cell, slot, cmem, ccnt, ncoll,
        heap, hpos, tev, epart, ecnt, edir, ptime, ppart, pcnt, scan9, cnt):
    """Process events until ncoll_target collisions; cnt[0..4] += collisions, crossings, stale,
    pair tests, 27-rescans on crossing (scan9=False).  cnt[9] = error flag.  Returns t."""
    N = r.shape[0]
    done = 0
    while done < ncoll_target:
        i = heap[0]
        t = tev[i]
        j = epart[i]
        if j >= 0:
            if ncoll[j] != ecnt[i]:
                cnt[2] += 1
                advance(r, v, tl, i, t)
                cnt[3] += predict_full(i, t, r, v, tl, cc, nc, w, cmem, ccnt, L, ncoll,
                                       heap, hpos, tev, epart, ecnt, edir, ptime, ppart, pcnt, N)
            else:
                advance(r, v, tl, i, t)
                advance(r, v, tl, j, t)
                collide(r, v, i, j, L)
                ncoll[i] += 1
                ncoll[j] += 1
                done += 1
                cnt[0] += 1
                cnt[3] += predict_full(i, t, r, v, tl, cc, nc, w, cmem, ccnt, L, ncoll,
                                       heap, hpos, tev, epart, ecnt, edir, ptime, ppart, pcnt, N)
                cnt[3] += predict_full(j, t, r, v, tl, cc, nc, w, cmem, ccnt, L, ncoll,
                                       heap, hpos, tev, epart, ecnt, edir, ptime, ppart, pcnt, N)
        else:
            cnt[1] += 1
            advance(r, v, tl, i, t)
            code = edir[i]
            a = code >> 1
            sgn = 2 * (code & 1) - 1
            # move i to the neighbouring cell (wrapping the coordinate at the box faces)
            c0 = cell[i]
            s = slot[i]
            last = cmem[c0, ccnt[c0] - 1]
            cmem[c0, s] = last
            slot[last] = s
            ccnt[c0] -= 1
            k = cc[i, a] + sgn
            if k >= nc:
                k = 0
                r[i, a] -= L
            elif k < 0:
                k = nc - 1
                r[i, a] += L
            cc[i, a] = k
            c1 = (cc[i, 0] * nc + cc[i, 1]) * nc + cc[i, 2]
            if ccnt[c1] >= CAP:
                cnt[9] = 1
                return t
            cmem[c1, ccnt[c1]] = i
            slot[i] = ccnt[c1]
            ccnt[c1] += 1
            cell[i] = c1
            # the kept candidate may have gone stale: it is kept anyway (as the production engine
            # does) -- no unknown pair can come before its time, and when it pops it is a stale
            # event that re-predicts i over all 27 cells
            if scan9:
                best, bj, nt = scan_cells(i, t, r, v, tl, cc, nc, cmem, ccnt, L, a, sgn)
                cnt[3] += nt
                if best < ptime[i]:
                    ptime[i] = best
                    ppart[i] = bj
                    pcnt[i] = ncoll[bj]
                tc, code2 = cross_time(i, t, r, v, cc, w)
                set_event(i, heap, hpos, tev, epart, ecnt, edir, ptime, ppart, pcnt, tc, code2, N)
            else:
                cnt[4] += 1
                cnt[3] += predict_full(i, t, r, v, tl, cc, nc, w, cmem, ccnt, L, ncoll,
                                       heap, hpos, tev, epart, ecnt, edir, ptime, ppart, pcnt, N)
    return t


@njit(cache=True)
def setup_cells(r, nc, w, cc, cell, slot, cmem, ccnt):
    N = r.shape[0]
    for i in range(N):
        for a in range(3):
            k = int(r[i, a] / w)
            if k >= nc:
                k = nc - 1
            cc[i, a] = k
        c = (cc[i, 0] * nc + cc[i, 1]) * nc + cc[i, 2]
        if ccnt[c] >= CAP:
            return False
        cmem[c, ccnt[c]] = i
        slot[i] = ccnt[c]
        ccnt[c] += 1
        cell[i] = c
    return True


@njit(cache=True)
def predict_all(t, r, v, tl, cc, nc, w, cmem, ccnt, L, ncoll,
                heap, hpos, tev, epart, ecnt, edir, ptime, ppart, pcnt):
    N = r.shape[0]
    # fill events first, then build the heap once
    for i in range(N):
        best, bj, nt = scan_cells(i, t, r, v, tl, cc, nc, cmem, ccnt, L, -1, 0)
        ptime[i] = best
        ppart[i] = bj
        if bj >= 0:
            pcnt[i] = ncoll[bj]
        tc, code = cross_time(i, t, r, v, cc, w)
        if best < tc:
            tev[i] = best; epart[i] = bj; ecnt[i] = pcnt[i]
        else:
            tev[i] = tc; epart[i] = -1; edir[i] = code
    heap_build(heap, hpos, tev, N)


@njit(cache=True)
def sync(t, r, v, tl, tev, ptime):
    """Advance everybody to t and shift the clock to 0 (positions stay in their cells:
    no crossing is due before t)."""
    N = r.shape[0]
    for i in range(N):
        advance(r, v, tl, i, t)
        tl[i] = 0.0
        tev[i] -= t
        ptime[i] -= t


class CellSim:
    name = "cells"

    def __init__(self, L, r, v, scan9=True, width=1.0, packed=True):
        self.N = N = r.shape[0]
        self.L = L
        self.nc = nc = int(L // width)
        assert nc >= 3
        self.w = L / nc
        if packed:   # one 64-byte record per particle: x y z vx vy vz t_local (pad)
            self.rec = np.zeros((N, 8))
            self.r = self.rec[:, 0:3]; self.v = self.rec[:, 3:6]; self.tl = self.rec[:, 6]
            self.r[:] = r; self.v[:] = v
        else:
            self.r = r.copy(); self.v = v.copy()
            self.tl = np.zeros(N)
        self.cc = np.zeros((N, 3), np.int64)
        self.cell = np.zeros(N, np.int64); self.slot = np.zeros(N, np.int64)
        self.cmem = np.zeros((nc ** 3, CAP), np.int64); self.ccnt = np.zeros(nc ** 3, np.int64)
        self.ncoll = np.zeros(N, np.int64)
        self.heap, self.hpos = tree_alloc(N)
        self.tev = np.zeros(N); self.epart = np.zeros(N, np.int64)
        self.ecnt = np.zeros(N, np.int64); self.edir = np.zeros(N, np.int64)
        self.ptime = np.zeros(N); self.ppart = np.zeros(N, np.int64); self.pcnt = np.zeros(N, np.int64)
        self.scan9 = scan9
        self.cnt = np.zeros(10, np.int64)
        self.t = 0.0
        self.time_total = 0.0
        assert setup_cells(self.r, nc, self.w, self.cc, self.cell, self.slot, self.cmem, self.ccnt)
        predict_all(0.0, self.r, self.v, self.tl, self.cc, nc, self.w, self.cmem, self.ccnt, L,
                    self.ncoll, self.heap, self.hpos, self.tev, self.epart, self.ecnt, self.edir,
                    self.ptime, self.ppart, self.pcnt)

    def run(self, ncoll):
        self.t = run(ncoll, self.t, self.L, self.nc, self.w, self.r, self.v, self.tl, self.cc,
                     self.cell, self.slot, self.cmem, self.ccnt, self.ncoll, self.heap, self.hpos,
                     self.tev, self.epart, self.ecnt, self.edir, self.ptime, self.ppart, self.pcnt,
                     self.scan9, self.cnt)
        assert self.cnt[9] == 0, "cell overflow"

    def sync(self):
        sync(self.t, self.r, self.v, self.tl, self.tev, self.ptime)
        self.time_total += self.t
        self.t = 0.0
        heap_build(self.heap, self.hpos, self.tev, self.N)

    def counters(self):
        c = self.cnt
        return dict(coll=c[0], other=c[1], stale=c[2], tests=c[3], full_on_cross=c[4])

    def reset_counters(self):
        self.cnt[:] = 0

    def list_length(self):
        return 27 * self.N / self.nc ** 3   # mean number of particles in the 27 cells (incl. self)
