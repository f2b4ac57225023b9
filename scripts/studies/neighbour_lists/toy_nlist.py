"""Toy EDMD (b): per-particle Verlet neighbour lists with skin delta (Smallenburg-style).
Each particle i has a shell centre R_i (its position at its last rebuild) and must stay within
delta/2 of it; its rebuild event is the exact time |r_i(t) - R_i| = delta/2.  The lists are
symmetric and hold all pairs with |R_i - R_j| <= sigma + delta (minimum image).  While both are
inside their shells, a pair not listed cannot touch (|r_i - r_j| >= |R_i - R_j| - delta > sigma).
On a rebuild, i is wrapped into the box, R_i := r_i, i is moved in a cell grid of the R's
(width >= sigma + delta), removed from its old neighbours' lists and the new list is built
from the 27 cells (and i is added to each new neighbour's list).  One event per particle =
earliest of (best contact over its list, its rebuild), in the same binary heap as toy (a);
lazy invalidation of pair events by collision counters (stale events).  Exact."""
import numpy as np
from numba import njit
from common import (INF, heap_update, heap_build, advance, pair_time, collide)

EPS_CUT = 1e-12   # relative margin on the list cut-off against round-off (conservative)


@njit(cache=True)
def rebuild_time(i, t, r, v, R, half):
    dx = r[i, 0] - R[i, 0]
    dy = r[i, 1] - R[i, 1]
    dz = r[i, 2] - R[i, 2]
    a = v[i, 0] ** 2 + v[i, 1] ** 2 + v[i, 2] ** 2
    b = dx * v[i, 0] + dy * v[i, 1] + dz * v[i, 2]
    c = dx * dx + dy * dy + dz * dz - half * half
    if c > 0.0:
        c = 0.0
    if a == 0.0:
        return INF
    disc = b * b - a * c
    # positive root of a s^2 + 2 b s + c = 0 (c <= 0)
    if b > 0.0:
        s = -c / (b + np.sqrt(disc))
    else:
        s = (-b + np.sqrt(disc)) / a
    return t + s


@njit(cache=True)
def scan_list(i, t, r, v, tl, nbr, nnb, L):
    best = INF
    bj = -1
    m = nnb[i]
    for k in range(m):
        j = nbr[i, k]
        tt = pair_time(r, v, tl, i, j, t, L)
        if tt < best:
            best = tt
            bj = j
    return best, bj, m


@njit(cache=True)
def predict(i, t, r, v, tl, R, half, nbr, nnb, L, ncoll, heap, hpos, tev, epart, ecnt, N):
    best, bj, nt = scan_list(i, t, r, v, tl, nbr, nnb, L)
    tr = rebuild_time(i, t, r, v, R, half)
    if best < tr:
        tev[i] = best
        epart[i] = bj
        ecnt[i] = ncoll[bj]
    else:
        tev[i] = tr
        epart[i] = -1
    heap_update(heap, hpos, tev, i, N)
    return nt


@njit(cache=True)
def cell_of(R, i, ncb, wb):
    c = 0
    for a in range(3):
        k = int(R[i, a] / wb)
        if k >= ncb:
            k = ncb - 1
        c = c * ncb + k
    return c


@njit(cache=True)
def build_list(i, R, L, rc2, ncb, wb, cell, nbr, nnb, cmem, ccnt):
    """Append to i's (empty) list and to each new neighbour's list all j with |R_i-R_j|^2 <= rc2.
    Returns (number of centre-distance tests, error flag)."""
    hL = 0.5 * L
    c = cell[i]
    cz = c % ncb
    cy = (c // ncb) % ncb
    cx = c // (ncb * ncb)
    nt = 0
    for ox in range(-1, 2):
        x = cx + ox
        if x < 0:
            x += ncb
        elif x >= ncb:
            x -= ncb
        for oy in range(-1, 2):
            y = cy + oy
            if y < 0:
                y += ncb
            elif y >= ncb:
                y -= ncb
            for oz in range(-1, 2):
                z = cz + oz
                if z < 0:
                    z += ncb
                elif z >= ncb:
                    z -= ncb
                cc = (x * ncb + y) * ncb + z
                for s in range(ccnt[cc]):
                    j = cmem[cc, s]
                    if j == i:
                        continue
                    nt += 1
                    dx = R[j, 0] - R[i, 0]
                    dy = R[j, 1] - R[i, 1]
                    dz = R[j, 2] - R[i, 2]
                    if dx > hL:
                        dx -= L
                    elif dx < -hL:
                        dx += L
                    if dy > hL:
                        dy -= L
                    elif dy < -hL:
                        dy += L
                    if dz > hL:
                        dz -= L
                    elif dz < -hL:
                        dz += L
                    if dx * dx + dy * dy + dz * dz <= rc2:
                        if nnb[i] >= nbr.shape[1] or nnb[j] >= nbr.shape[1]:
                            return nt, 1
                        nbr[i, nnb[i]] = j
                        nnb[i] += 1
                        nbr[j, nnb[j]] = i
                        nnb[j] += 1
    return nt, 0


@njit(cache=True)
def rebuild(i, t, r, v, tl, R, L, rc2, ncb, wb, cell, slot, nbr, nnb, cmem, ccnt):
    advance(r, v, tl, i, t)
    for a in range(3):
        if r[i, a] >= L:
            r[i, a] -= L
        elif r[i, a] < 0.0:
            r[i, a] += L
        R[i, a] = r[i, a]
    c1 = cell_of(R, i, ncb, wb)
    c0 = cell[i]
    if c1 != c0:
        s = slot[i]
        last = cmem[c0, ccnt[c0] - 1]
        cmem[c0, s] = last
        slot[last] = s
        ccnt[c0] -= 1
        if ccnt[c1] >= cmem.shape[1]:
            return 0, 1
        cmem[c1, ccnt[c1]] = i
        slot[i] = ccnt[c1]
        ccnt[c1] += 1
        cell[i] = c1
    # remove i from its old neighbours' lists
    for k in range(nnb[i]):
        j = nbr[i, k]
        m = nnb[j]
        for q in range(m):
            if nbr[j, q] == i:
                nbr[j, q] = nbr[j, m - 1]
                nnb[j] = m - 1
                break
    nnb[i] = 0
    return build_list(i, R, L, rc2, ncb, wb, cell, nbr, nnb, cmem, ccnt)


@njit(cache=True)
def run(ncoll_target, t, L, half, rc2, ncb, wb, r, v, tl, R, cell, slot, nbr, nnb, cmem, ccnt,
        ncoll, heap, hpos, tev, epart, ecnt, cnt):
    """cnt[0..4] += collisions, rebuilds, stale, pair tests, centre-distance (build) tests;
    cnt[9] error flag."""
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
                cnt[3] += predict(i, t, r, v, tl, R, half, nbr, nnb, L, ncoll, heap, hpos, tev,
                                  epart, ecnt, N)
            else:
                advance(r, v, tl, i, t)
                advance(r, v, tl, j, t)
                collide(r, v, i, j, L)
                ncoll[i] += 1
                ncoll[j] += 1
                done += 1
                cnt[0] += 1
                cnt[3] += predict(i, t, r, v, tl, R, half, nbr, nnb, L, ncoll, heap, hpos, tev,
                                  epart, ecnt, N)
                cnt[3] += predict(j, t, r, v, tl, R, half, nbr, nnb, L, ncoll, heap, hpos, tev,
                                  epart, ecnt, N)
        else:
            cnt[1] += 1
            nt, err = rebuild(i, t, r, v, tl, R, L, rc2, ncb, wb, cell, slot, nbr, nnb, cmem, ccnt)
            cnt[4] += nt
            if err:
                cnt[9] = 1
                return t
            cnt[3] += predict(i, t, r, v, tl, R, half, nbr, nnb, L, ncoll, heap, hpos, tev,
                              epart, ecnt, N)
    return t


@njit(cache=True)
def setup(r, R, L, rc2, ncb, wb, cell, slot, nbr, nnb, cmem, ccnt):
    N = r.shape[0]
    for i in range(N):
        for a in range(3):
            R[i, a] = r[i, a]
        c = cell_of(R, i, ncb, wb)
        if ccnt[c] >= cmem.shape[1]:
            return False
        cmem[c, ccnt[c]] = i
        slot[i] = ccnt[c]
        ccnt[c] += 1
        cell[i] = c
    hL = 0.5 * L
    # symmetric lists: each pair once (j > i) from the 27 cells
    for i in range(N):
        c = cell[i]
        cz = c % ncb
        cy = (c // ncb) % ncb
        cx = c // (ncb * ncb)
        for ox in range(-1, 2):
            for oy in range(-1, 2):
                for oz in range(-1, 2):
                    cc = (((cx + ox) % ncb) * ncb + (cy + oy) % ncb) * ncb + (cz + oz) % ncb
                    for s in range(ccnt[cc]):
                        j = cmem[cc, s]
                        if j <= i:
                            continue
                        d2 = 0.0
                        for a in range(3):
                            d = R[j, a] - R[i, a]
                            if d > hL:
                                d -= L
                            elif d < -hL:
                                d += L
                            d2 += d * d
                        if d2 <= rc2:
                            if nnb[i] >= nbr.shape[1] or nnb[j] >= nbr.shape[1]:
                                return False
                            nbr[i, nnb[i]] = j
                            nnb[i] += 1
                            nbr[j, nnb[j]] = i
                            nnb[j] += 1
    return True


@njit(cache=True)
def predict_all(t, r, v, tl, R, half, nbr, nnb, L, ncoll, heap, hpos, tev, epart, ecnt):
    N = r.shape[0]
    for i in range(N):
        best, bj, nt = scan_list(i, t, r, v, tl, nbr, nnb, L)
        tr = rebuild_time(i, t, r, v, R, half)
        if best < tr:
            tev[i] = best; epart[i] = bj; ecnt[i] = ncoll[bj]
        else:
            tev[i] = tr; epart[i] = -1
    heap_build(heap, hpos, tev, N)


@njit(cache=True)
def sync(t, r, v, tl, tev):
    N = r.shape[0]
    for i in range(N):
        advance(r, v, tl, i, t)
        tl[i] = 0.0
        tev[i] -= t


@njit(cache=True)
def check_lists(R, L, rc2, nbr, nnb):
    """Brute-force O(N^2) check that list membership == (|R_i - R_j|^2 <= rc2), symmetric."""
    N = R.shape[0]
    hL = 0.5 * L
    bad = 0
    mark = np.zeros(N, np.int64)
    for i in range(N):
        for k in range(nnb[i]):
            mark[nbr[i, k]] += 1
        for j in range(N):
            if j == i:
                continue
            d2 = 0.0
            for a in range(3):
                d = R[j, a] - R[i, a]
                if d > hL:
                    d -= L
                elif d < -hL:
                    d += L
                d2 += d * d
            want = 1 if d2 <= rc2 else 0
            if mark[j] != want:
                bad += 1
        for k in range(nnb[i]):
            mark[nbr[i, k]] = 0
    return bad


class NlistSim:
    name = "nlist"

    def __init__(self, L, r, v, delta, packed=False):
        self.N = N = r.shape[0]
        self.L = L
        self.delta = delta
        self.half = 0.5 * delta
        self.rc2 = ((1.0 + delta) * (1.0 + EPS_CUT)) ** 2
        self.ncb = ncb = int(L // (1.0 + delta))
        assert ncb >= 3
        self.wb = L / ncb
        if packed:   # one 64-byte record per particle: x y z vx vy vz t_local (pad)
            self.rec = np.zeros((N, 8))
            self.r = self.rec[:, 0:3]; self.v = self.rec[:, 3:6]; self.tl = self.rec[:, 6]
            self.r[:] = r; self.v[:] = v
        else:
            self.r = r.copy(); self.v = v.copy()
            self.tl = np.zeros(N)
        self.R = np.zeros((N, 3))
        self.cell = np.zeros(N, np.int64); self.slot = np.zeros(N, np.int64)
        n = N / L ** 3
        capn = int(16 * np.ceil((12 + 2.5 * n * 4 / 3 * np.pi * (1 + delta) ** 3) / 16))
        capc = int(8 * np.ceil((12 + 3 * n * self.wb ** 3) / 8))
        self.nbr = np.zeros((N, capn), np.int64); self.nnb = np.zeros(N, np.int64)
        self.cmem = np.zeros((ncb ** 3, capc), np.int64); self.ccnt = np.zeros(ncb ** 3, np.int64)
        self.ncoll = np.zeros(N, np.int64)
        self.heap = np.zeros(N, np.int64); self.hpos = np.zeros(N, np.int64)
        self.tev = np.zeros(N); self.epart = np.zeros(N, np.int64); self.ecnt = np.zeros(N, np.int64)
        self.cnt = np.zeros(10, np.int64)
        self.t = 0.0
        self.time_total = 0.0
        assert setup(self.r, self.R, L, self.rc2, ncb, self.wb, self.cell, self.slot, self.nbr,
                     self.nnb, self.cmem, self.ccnt)
        predict_all(0.0, self.r, self.v, self.tl, self.R, self.half, self.nbr, self.nnb, L,
                    self.ncoll, self.heap, self.hpos, self.tev, self.epart, self.ecnt)

    def run(self, ncoll):
        self.t = run(ncoll, self.t, self.L, self.half, self.rc2, self.ncb, self.wb, self.r,
                     self.v, self.tl, self.R, self.cell, self.slot, self.nbr, self.nnb, self.cmem,
                     self.ccnt, self.ncoll, self.heap, self.hpos, self.tev, self.epart, self.ecnt,
                     self.cnt)
        assert self.cnt[9] == 0, "list/cell overflow"

    def sync(self):
        sync(self.t, self.r, self.v, self.tl, self.tev)
        self.time_total += self.t
        self.t = 0.0

    def counters(self):
        c = self.cnt
        return dict(coll=c[0], other=c[1], stale=c[2], tests=c[3], build_tests=c[4])

    def reset_counters(self):
        self.cnt[:] = 0

    def list_length(self):
        return self.nnb.mean()

    def shell_violation(self):
        """max |r_i - R_i| - delta/2 over particles (positions synchronised)."""
        d = np.sqrt(((self.r - self.R) ** 2).sum(1))
        return d.max() - self.half
