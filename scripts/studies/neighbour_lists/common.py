"""Shared pieces of the two toy EDMDs (identical in both): indexed binary min-heap over one
event time per particle, straight-line advance, exact pair contact time, elastic collision,
FCC start, independent overlap check.  Unit mass, sigma = 1, periodic cube of side L."""
import numpy as np
from numba import njit

INF = np.inf


@njit(cache=True)
def sift_up(heap, hpos, tev, k):
    i = heap[k]
    t = tev[i]
    while k > 0:
        p = (k - 1) >> 1
        j = heap[p]
        if tev[j] <= t:
            break
        heap[k] = j
        hpos[j] = k
        k = p
    heap[k] = i
    hpos[i] = k
    return k


@njit(cache=True)
def sift_down(heap, hpos, tev, k, n):
    i = heap[k]
    t = tev[i]
    while True:
        c = 2 * k + 1
        if c >= n:
            break
        if c + 1 < n and tev[heap[c + 1]] < tev[heap[c]]:
            c += 1
        j = heap[c]
        if tev[j] >= t:
            break
        heap[k] = j
        hpos[j] = k
        k = c
    heap[k] = i
    hpos[i] = k


@njit(cache=True)
def heap_update(heap, hpos, tev, i, n):
    k = hpos[i]
    if sift_up(heap, hpos, tev, k) == k:
        sift_down(heap, hpos, tev, k, n)


@njit(cache=True)
def heap_build(heap, hpos, tev, n):
    for k in range(n):
        heap[k] = k
        hpos[k] = k
    for k in range(n // 2 - 1, -1, -1):
        sift_down(heap, hpos, tev, k, n)


@njit(cache=True)
def heap_check(heap, hpos, tev, n):
    for k in range(n):
        if hpos[heap[k]] != k:
            return False
        if k > 0 and tev[heap[(k - 1) >> 1]] > tev[heap[k]]:
            return False
    return True


@njit(cache=True)
def advance(r, v, tl, i, t):
    dt = t - tl[i]
    r[i, 0] += v[i, 0] * dt
    r[i, 1] += v[i, 1] * dt
    r[i, 2] += v[i, 2] * dt
    tl[i] = t


@njit(cache=True)
def pair_time(r, v, tl, i, j, t, L):
    """Absolute contact time of i (at time t, tl[i] == t) and j (at tl[j]), inf if none.
    |separation| < 1.5 L always holds here (both positions within L + skin of [0, L))."""
    hL = 0.5 * L
    dtj = t - tl[j]
    dx = r[j, 0] + v[j, 0] * dtj - r[i, 0]
    dy = r[j, 1] + v[j, 1] * dtj - r[i, 1]
    dz = r[j, 2] + v[j, 2] * dtj - r[i, 2]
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
    ux = v[j, 0] - v[i, 0]
    uy = v[j, 1] - v[i, 1]
    uz = v[j, 2] - v[i, 2]
    b = dx * ux + dy * uy + dz * uz
    if b >= 0.0:
        return INF
    c = dx * dx + dy * dy + dz * dz - 1.0
    u2 = ux * ux + uy * uy + uz * uz
    disc = b * b - u2 * c
    if disc < 0.0:
        return INF
    if c <= 0.0:          # touching (round-off) and approaching: now
        return t
    return t + c / (-b + np.sqrt(disc))


@njit(cache=True)
def collide(r, v, i, j, L):
    """Elastic, equal masses; both particles already advanced to the contact time."""
    hL = 0.5 * L
    dx = r[j, 0] - r[i, 0]
    dy = r[j, 1] - r[i, 1]
    dz = r[j, 2] - r[i, 2]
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
    q = ((v[j, 0] - v[i, 0]) * dx + (v[j, 1] - v[i, 1]) * dy + (v[j, 2] - v[i, 2]) * dz) \
        / (dx * dx + dy * dy + dz * dz)
    v[i, 0] += q * dx
    v[i, 1] += q * dy
    v[i, 2] += q * dz
    v[j, 0] -= q * dx
    v[j, 1] -= q * dy
    v[j, 2] -= q * dz


def fcc_start(N, phi, seed):
    """FCC lattice (N = 4 m^3) in a cube at solid fraction phi; Maxwell velocities, zero
    momentum, rescaled to T = 1 per component exactly (sum v^2 = 3 N)."""
    m = int(round((N / 4) ** (1 / 3)))
    assert 4 * m ** 3 == N
    L = (N * np.pi / (6 * phi)) ** (1 / 3)
    a = L / m
    base = np.array([[0, 0, 0], [.5, .5, 0], [.5, 0, .5], [0, .5, .5]]) + 0.25
    g = np.array([[x, y, z] for x in range(m) for y in range(m) for z in range(m)], float)
    r = ((g[:, None, :] + base[None, :, :]).reshape(-1, 3) * a) % L
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((N, 3))
    v -= v.mean(axis=0)
    v *= np.sqrt(3 * N / (v * v).sum())
    return L, r, v


@njit(cache=True)
def min_distance(r, L):
    """Independent check: minimum image pair distance of all positions (already synchronised),
    via a fresh cell grid of width >= 1; returns min over pairs closer than one cell."""
    N = r.shape[0]
    nc = int(L // 1.0)
    w = L / nc
    head = -np.ones(nc * nc * nc, np.int64)
    nxt = -np.ones(N, np.int64)
    cc = np.empty((N, 3), np.int64)
    for i in range(N):
        for a in range(3):
            x = r[i, a] % L
            c = int(x / w)
            if c >= nc:
                c = nc - 1
            cc[i, a] = c
        c = (cc[i, 0] * nc + cc[i, 1]) * nc + cc[i, 2]
        nxt[i] = head[c]
        head[c] = i
    hL = 0.5 * L
    best = 1e300
    for i in range(N):
        for ox in range(-1, 2):
            for oy in range(-1, 2):
                for oz in range(-1, 2):
                    c = (((cc[i, 0] + ox) % nc) * nc + (cc[i, 1] + oy) % nc) * nc + (cc[i, 2] + oz) % nc
                    j = head[c]
                    while j >= 0:
                        if j > i:
                            d2 = 0.0
                            for a in range(3):
                                d = (r[j, a] - r[i, a]) % L
                                if d > hL:
                                    d -= L
                                d2 += d * d
                            if d2 < best:
                                best = d2
                        j = nxt[j]
    return np.sqrt(best)
