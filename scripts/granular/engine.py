"""Event-driven MD of smooth inelastic hard spheres on a vibrating plate (Numba kernel).

The whole algorithm, top to bottom, in one file.

State (N particles, each with its own clock)
    pos[i, :], vel[i, :]   position and velocity of particle i, valid at its clock tp[i]
    tp[i]                  the particle's clock: the time its pos/vel refer to
    tlast[i]               time of its last collision (for the TC collapse guard)
    ncoll[i]               number of collisions it took part in (validates predicted pair events;
                           int32, compared only for equality, so wrap-around is harmless)
    cell_of[i], cell_head[c], cell_next[i], cell_prev[i]
                           cell list: doubly linked list of the particles in each cell
    cell_occ[c // 64]      bit c % 64 set while cell c is occupied (most cells are empty: the
                           scan tests these bits, which stay in cache, before touching a head)
    plate_t[i], plate_n[i] cached plate-collision time, valid while ncoll[i] == plate_n[i] (a
                           sine plate's not searched while i cannot reach it before its side walls)
The per-particle fields are views into one 128-byte record per slot (run.RECORD): what a pair
test reads of a neighbour (pos, vel, tp, cell_next) shares one cache line.

Event calendar (one event per slot; slots 0..N-1 are the particles, slot N is the sampler)
    coll_t[i], ev_type[i], ev_partner[i], ev_pcount[i]
                           i's next collision: time, kind, partner (particle or wall) and the
                           partner's ncoll when the pair event was predicted
    cross_t[i], cross_face[i]
                           i's next cell crossing (kept apart, so a crossing rescans only the
                           9 cells that became adjacent, not all 27)
    ev_t[s]                the slot's next event time, min(coll_t, cross_t) for a particle
    tree, tree_t           a tournament tree of fan-out 8 over the M = 8^D >= N+1 slots: node
                           tree[k] is the winner (earliest slot, ties to the lower one) of its 8
                           children and tree_t[k] that winner's time; tree[1] is the next event.
                           The 8 children of a node are adjacent (one cache line of times), the
                           bottom nodes' children are ev_t itself, and the whole tree is M/7
                           nodes, so an update touches D lines that stay in cache.

Free flight is a parabola under gravity g along -z; the relative motion of a pair is linear,
so pair collision times are roots of a quadratic; side-wall and cell-face times are linear
(quadratic in z). The triangle plate gives one quadratic per linear segment. The sine plate's
earliest contact, h(t) = z(t) - r_p - a sin(wt) = 0, is found by safe steps: with |h''| <= M =
g + a w^2, h(t+s) >= h + h' s - M s^2/2 > 0 for s below that quadratic's root, so no step can
pass the first root; near a simple root the steps become Newton steps from below.

Each pair event lives in the slot of the particle that predicted it: a particle's event is the
earliest of everything it can meet, so the next collision of the system is always on top (or
it becomes so when an earlier event of that particle turns out stale). Neighbours are not
rescheduled (Rapaport's scheme): that gave them events that mostly went stale (0.31 stale
events per collision at phi = 0.1, now 0.17). An invalid pair event (the partner collided
since) is recomputed when it reaches the top.

Collision rules (m = 1):
    pair   v1' = v1 - (1+e)/2 [(v1-v2).n] n,  v2' = v2 + (1+e)/2 [(v1-v2).n] n
    wall   v_normal' = -e_w v_normal, tangential unchanged
    plate  v_z' = 2 V_b(t) - v_z (elastic in the plate frame)
Guards (each counted): TC model (e = 1 if either particle collided within t_c, McNamara &
Luding 1998), and a minimum separation speed v_stick after a plate collision.
Checks (each recorded, for every run): the gap a particle had when snapped onto the plate at
its contact (plate_snap: round-off if contact times are right, either sign), and sine-plate
searches that ran out of iterations (C_PLATE_CAP: the time returned is then no contact).
"""
import math

import numpy as np
from llvmlite import ir
from numba import njit
from numba.core import cgutils, types
from numba.extending import intrinsic
from numba.np.arrayobj import populate_array

# ---- event kinds --------------------------------------------------------------------------
EV_NONE = 0
EV_PAIR = 1
EV_WALL = 2
EV_PLATE = 3
EV_CELL = 4
EV_SAMPLE = 5
FACE_WALL = -2   # predict's face after a side-wall collision (see there)

# ---- drive codes ----------------------------------------------------------------------------
DRIVE_STATIC = 0
DRIVE_SINE = 1
DRIVE_TRIANGLE = 2
DRIVE_CODES = {"static": DRIVE_STATIC, "sine": DRIVE_SINE, "triangle": DRIVE_TRIANGLE}

# ---- float parameters P[...] ----------------------------------------------------------------
P_L = 0          # box side
P_R = 1          # particle radius
P_G = 2          # gravity
P_EP = 3         # particle restitution
P_EW = 4         # wall restitution
P_A = 5          # plate amplitude
P_OMEGA = 6      # plate angular frequency
P_WX = 7         # cell width in x and y
P_WZ = 8         # cell height
P_ZBASE = 9      # bottom of the lowest cell layer
P_TC = 10        # TC guard duration
P_VSTICK = 11    # minimum separation speed after a plate collision
P_DT = 12        # sampling interval
P_ZMIN = 13      # profile range
P_DZ = 14        # profile bin width
P_HZLO = 15      # histogram layer
P_HZHI = 16
P_HVMAX = 17     # histogram velocity range
P_T0S = 18       # time of sample number 0 (moves with rebasing)
NP = 19

# ---- integer parameters I[...] --------------------------------------------------------------
I_N = 0
I_NCX = 1        # cells in x and y
I_NCZ = 2        # cell layers in z (the top one is open to z = +inf)
I_PERIODIC = 3
I_DRIVE = 4
I_M = 5          # leaves of the tournament tree
I_NZB = 6        # profile bins
I_NHB = 7        # histogram bins
I_PROF = 8       # diagnostics on/off
I_HIST = 9
I_BUDGET = 10
I_KS = 11        # index of the next sample (global, since sampling started)
I_PLATE_CAP = 12  # iteration cap of the sine-plate search (MAX_PLATE_ITER; lower only in tests)
I_SUB = 13       # sample ticks per row of S: profiles and histograms sample every tick, S every I_SUB
I_SUBK = 14      # ticks since the last row of S
NI = 15

# ---- counters C[...] ------------------------------------------------------------------------
C_EVENTS = 0
C_PP = 1
C_WALL = 2
C_PLATE = 3
C_CELL = 4
C_GUARD_TC = 5
C_GUARD_STICK = 6
C_INVALID = 7
C_PLATE_ITER = 8     # total safe-step iterations in sine-plate predictions
C_PLATE_FIX = 9      # particle found below the plate by more than round-off (should stay 0)
C_SAMPLES = 10
C_PLATE_CAP = 11     # sine-plate searches stopped by the iteration cap (not a contact: should stay 0)
NC = 12

# ---- per-sample series columns S[k, ...] (events between sample k-1 and k) -------------------
S_TX = 0
S_TY = 1
S_TZ = 2
S_EIN = 3
S_EPP = 4
S_EW = 5
S_EZ = 6
S_ETOT = 7
S_NPP = 8
S_VIR = 9        # collision virial sum r_ij . dp_i over pair collisions (pressure)
S_NPL = 10       # plate collisions (budget on)
S_DPPL = 11      # sum of m (v_z' - v_z) over plate collisions (budget on)
S_NW = 12        # side-wall collisions (budget on)
NS = 13

# ---- the accumulator acc[...] that take_sample copies into S[k, ...] and clears ------------
A_EIN = 0
A_EPP = 1
A_EW = 2
A_EZ = 3
A_NPP = 4
A_VIR = 5
A_NPL = 6
A_DPPL = 7
A_NW = 8
NA_SAMPLE = 9    # acc[:NA_SAMPLE] is per sample interval
A_SNAP = 9       # NOT cleared by samples: signed plate snap z - r_p - z_b of largest |.| so far
NA = 10

# ---- profile accumulator columns ------------------------------------------------------------
PR_N = 0
PR_VX2 = 1
PR_VY2 = 2
PR_VZ2 = 3
PR_ND = 4
PR_VX2D = 5
PR_VY2D = 6
PR_VZ2D = 7
NPR = 8

# Every jitted function is compiled without Numba's reference counting (NRT). With it, a function
# taking arrays increfs and decrefs some of them (atomic instructions) on entry and exit wherever
# Numba's pruning pass misses the pair, and an inlined body refcounts its arrays in the caller:
# perf on the JIT code put 57 % of the CPU time of the N = 32000 periodic gas in
# NRT_incref/NRT_decref. Nothing here allocates (predict's work arrays come from the caller,
# predict_scratch), so nothing is lost. Without refcounts, the helpers of the event loop can be
# inlined by Numba (`inlined`): LLVM alone leaves predict, tree_update, axis_cells, ... as calls
# that pass every array field by field.
kernel = njit(cache=True, _nrt=False)
inlined = njit(cache=True, _nrt=False, inline="always")

# One 128-byte record per calendar slot, 64-byte aligned (run.particle_records): what a pair
# test reads of a neighbour (position, velocity, clock and cell-list link) fills the first cache
# line, the event bookkeeping the second. The kernels get each field as its own (strided) array
# view, so their code is that of separate arrays while a particle costs two cache lines, not 15.
RECORD = np.dtype([("pos", "f8", 3), ("vel", "f8", 3), ("tp", "f8"), ("cell_next", "i4"),
                   ("ncoll", "i4"),
                   ("coll_t", "f8"), ("cross_t", "f8"), ("tlast", "f8"), ("plate_t", "f8"),
                   ("ev_pcount", "i4"), ("ev_partner", "i4"), ("cell_of", "i4"), ("cell_prev", "i4"),
                   ("ev_type", "i4"), ("cross_face", "i4"), ("plate_n", "i4"), ("_pad", "i4")])
assert RECORD.itemsize == 128 and RECORD.fields["ncoll"][1] + 4 == 64
REC_SIZE = RECORD.itemsize
R_VEL, R_TP, R_TLAST, R_NCOLL = (RECORD.fields[f][1] for f in ("vel", "tp", "tlast", "ncoll"))
R_COLL_T, R_CROSS_T, R_CROSS_FACE = (RECORD.fields[f][1] for f in ("coll_t", "cross_t", "cross_face"))
R_EV_TYPE, R_EV_PARTNER, R_EV_PCOUNT = (RECORD.fields[f][1] for f in ("ev_type", "ev_partner", "ev_pcount"))
R_CELL_OF, R_CELL_NEXT, R_CELL_PREV = (RECORD.fields[f][1] for f in ("cell_of", "cell_next", "cell_prev"))
R_PLATE_T, R_PLATE_N = (RECORD.fields[f][1] for f in ("plate_t", "plate_n"))

INF = np.inf
H_TOL = 1e-15        # [m] a sine-plate gap below this, while approaching, is a contact
MAX_PLATE_ITER = 100000


@intrinsic
def ctz(typingctx, x):
    """Index of the lowest set bit of the int64 x (x != 0)."""
    def codegen(context, builder, sig, args):
        i64 = ir.IntType(64)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(i64, [i64, ir.IntType(1)]),
                                            "llvm.cttz.i64")
        return builder.call(fn, [args[0], ir.Constant(ir.IntType(1), 1)])
    return types.int64(types.int64), codegen


@intrinsic
def opaque(typingctx, x):
    """The int64 x, passed through an empty asm statement that the optimiser cannot see into."""
    def codegen(context, builder, sig, args):
        i64 = ir.IntType(64)
        return builder.asm(ir.FunctionType(i64, [i64]), "", "=r,0", [args[0]], False, "opaque")
    return types.int64(types.int64), codegen


@intrinsic
def prefetch(typingctx, ary, idx):
    """Ask the CPU to start fetching the cache line of ary[idx] (a hint: no effect on results)."""
    def codegen(context, builder, sig, args):
        a = context.make_array(sig.args[0])(context, builder, args[0])
        k = context.cast(builder, args[1], sig.args[1], types.intp)
        ptr = cgutils.get_item_pointer(context, builder, sig.args[0], a, [k], wraparound=False)
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]),
                                            "llvm.prefetch.p0")
        # read, high temporal locality, data cache
        builder.call(fn, [builder.bitcast(ptr, i8p), ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()
    return types.void(ary, idx), codegen


@intrinsic
def record_view(typingctx, base, ary, off):
    """ary as the field at byte offset off of base's records: the same view, with its data
    pointer base's + off and its strides (REC_SIZE, itemsize) compile-time constants, so that
    the compiler indexes all fields from one register instead of ~16 (base, stride) pairs that
    spill. Valid only for views into the same records (on_records checks)."""
    if not isinstance(off, types.IntegerLiteral):
        return None                                   # retried with the literal offset
    offset = off.literal_value

    def codegen(context, builder, sig, args):
        aty = sig.args[1]
        b = context.make_array(sig.args[0])(context, builder, args[0])
        a = context.make_array(aty)(context, builder, args[1])
        out = context.make_array(aty)(context, builder)
        data = cgutils.pointer_add(builder, b.data, context.get_constant(types.intp, offset),
                                   return_type=a.data.type)
        item = context.get_abi_sizeof(context.get_data_type(aty.dtype))
        strides = [context.get_constant(types.intp, x) for x in [REC_SIZE] + [item] * (aty.ndim - 1)]
        populate_array(out, data=data, shape=a.shape, strides=cgutils.pack_array(builder, strides),
                       itemsize=a.itemsize, meminfo=a.meminfo, parent=a.parent)
        return out._getvalue()
    return ary(base, ary, off), codegen


# =============================================================================================
# plate kinematics
# =============================================================================================
@kernel
def plate_z(t, P, I):
    d = I[I_DRIVE]
    if d == DRIVE_SINE:
        return P[P_A] * math.sin(P[P_OMEGA] * t)
    if d == DRIVE_TRIANGLE:
        p = t * P[P_OMEGA] / (2.0 * math.pi)
        p = p - math.floor(p)
        if p < 0.25:
            return 4.0 * P[P_A] * p
        if p < 0.75:
            return P[P_A] * (2.0 - 4.0 * p)
        return P[P_A] * (4.0 * p - 4.0)
    return 0.0


@kernel
def plate_v(t, P, I):
    d = I[I_DRIVE]
    if d == DRIVE_SINE:
        return P[P_A] * P[P_OMEGA] * math.cos(P[P_OMEGA] * t)
    if d == DRIVE_TRIANGLE:
        p = t * P[P_OMEGA] / (2.0 * math.pi)
        p = p - math.floor(p)
        s = 4.0 * P[P_A] * P[P_OMEGA] / (2.0 * math.pi)
        if 0.25 <= p < 0.75:
            return -s
        return s
    return 0.0


# =============================================================================================
# free flight
# =============================================================================================
@inlined
def advance(i, t, pos, vel, tp, P):
    """Move particle i along its parabola to time t (updates its clock)."""
    dt = t - tp[i]
    if dt != 0.0:
        g = P[P_G]
        pos[i, 0] += vel[i, 0] * dt
        pos[i, 1] += vel[i, 1] * dt
        pos[i, 2] += (vel[i, 2] - 0.5 * g * dt) * dt
        vel[i, 2] -= g * dt
        tp[i] = t


@kernel
def fall_time(h, v, g):
    """Larger root s >= 0 of h + v s - g s^2/2 = 0 (the downward crossing), inf if none."""
    if g == 0.0:
        if v < 0.0:
            return max(h / -v, 0.0)
        return INF
    disc = v * v + 2.0 * g * h
    if disc < 0.0:
        return INF
    s = (v + math.sqrt(disc)) / g
    return max(s, 0.0)


@kernel
def rise_time(h, v, g):
    """Smaller root s >= 0 of h = v s - g s^2/2 with h >= 0 the height still to climb (upward
    crossing), inf if the apex stays below."""
    if v <= 0.0:
        return INF
    if g == 0.0:
        return max(h / v, 0.0)
    disc = v * v - 2.0 * g * h
    if disc < 0.0:
        return INF
    # s = (v - sqrt(disc))/g, written without cancellation
    return max(2.0 * h / (v + math.sqrt(disc)), 0.0)


# =============================================================================================
# collision rules (m = 1)
# =============================================================================================
@kernel
def collide_pair(i, j, e, pos, vel, L, periodic):
    """Smooth spheres, normal restitution e: v_i' = v_i - (1+e)/2 [(v_i-v_j).n] n, v_j' = v_j +
    (1+e)/2 [(v_i-v_j).n] n, n the unit vector from j to i. Both must be at the contact time.
    Returns the kinetic energy lost, (1-e^2)/4 ((v_i-v_j).n)^2, q_z of eq. (7) and the
    collision virial r_ij . dp_i = -sigma (1+e)/2 (v_i-v_j).n (> 0)."""
    nx = pos[i, 0] - pos[j, 0]
    ny = pos[i, 1] - pos[j, 1]
    nz = pos[i, 2] - pos[j, 2]
    if periodic:
        nx -= L * round(nx / L)
        ny -= L * round(ny / L)
        nz -= L * round(nz / L)
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    nx /= nn
    ny /= nn
    nz /= nn
    vn = ((vel[i, 0] - vel[j, 0]) * nx + (vel[i, 1] - vel[j, 1]) * ny
          + (vel[i, 2] - vel[j, 2]) * nz)
    q = 0.5 * (1.0 + e) * vn
    vzi0 = vel[i, 2]
    vzj0 = vel[j, 2]
    vel[i, 0] -= q * nx
    vel[i, 1] -= q * ny
    vel[i, 2] -= q * nz
    vel[j, 0] += q * nx
    vel[j, 1] += q * ny
    vel[j, 2] += q * nz
    qz = 0.5 * (vzi0 * vzi0 + vzj0 * vzj0 - vel[i, 2] * vel[i, 2] - vel[j, 2] * vel[j, 2])  # eq. (7)
    return 0.25 * (1.0 - e * e) * vn * vn, qz, -nn * q


@kernel
def collide_wall(v_normal, e):
    """Side wall: the normal component reverses and is scaled by e_w."""
    return -e * v_normal


@kernel
def collide_plate(vz, vb, v_stick):
    """Elastic in the plate frame: v_z' = 2 V_b - v_z; the separation speed v_z' - V_b is raised
    to at least v_stick (sticking guard; the caller counts when it acts)."""
    v1 = 2.0 * vb - vz
    if v1 - vb < v_stick:
        v1 = vb + v_stick
    return v1


# =============================================================================================
# event prediction
# =============================================================================================
@kernel
def contact_time(t, rx, ry, rz, ux, uy, uz, sig2):
    """When two spheres at separation r (at time t) with relative velocity u come within
    sqrt(sig2) of each other, or inf: the smaller root of |r + u s| = sig, if they approach
    (r.u < 0) and their paths come that close (discriminant >= 0); t itself if they already
    touch or overlap by round-off while approaching. Relative motion is linear (gravity cancels).
    predict runs this for every neighbour, so it is written with one branch: the root only for
    the hits."""
    bb = rx * ux + ry * uy + rz * uz
    cc = rx * rx + ry * ry + rz * rz - sig2
    u2 = ux * ux + uy * uy + uz * uz
    disc = bb * bb - u2 * cc
    # one branch, taken for the few hits: left to itself, LLVM splits it into a branch on bb < 0
    # (random, half the neighbours approach: mispredicted half the time) and one on disc
    if opaque(np.int64(bb < 0.0) & np.int64(disc >= 0.0)) != 0:
        return t if cc <= 0.0 else t + cc / (-bb + math.sqrt(disc))    # no cancellation
    return INF


@kernel
def pair_time(i, j, t, shx, shy, shz, pos, vel, tp, P):
    """Collision time of i and j (with j's image shifted by sh), or inf: contact_time of the two
    evaluated at time t without moving them (what predict does for each neighbour)."""
    g = P[P_G]
    di = t - tp[i]
    dj = t - tp[j]
    rx = (pos[i, 0] + vel[i, 0] * di) - (pos[j, 0] + vel[j, 0] * dj) + shx
    ry = (pos[i, 1] + vel[i, 1] * di) - (pos[j, 1] + vel[j, 1] * dj) + shy
    rz = ((pos[i, 2] + (vel[i, 2] - 0.5 * g * di) * di)
          - (pos[j, 2] + (vel[j, 2] - 0.5 * g * dj) * dj) + shz)
    ux = vel[i, 0] - vel[j, 0]
    uy = vel[i, 1] - vel[j, 1]
    uz = (vel[i, 2] - g * di) - (vel[j, 2] - g * dj)
    return contact_time(t, rx, ry, rz, ux, uy, uz, 4.0 * P[P_R] * P[P_R])


@kernel
def plate_time_sine(z, vz, t, P, max_iter):
    """Earliest t' >= t with z(t') = r_p + a sin(w t') while approaching, by safe steps.
    Returns (t', iterations, capped); capped: max_iter steps ran out, t' is not a contact."""
    g = P[P_G]
    a = P[P_A]
    w = P[P_OMEGA]
    r = P[P_R]
    M = g + a * w * w
    t0 = t
    it = 0
    while it < max_iter:
        it += 1
        s = t - t0
        zt = z + (vz - 0.5 * g * s) * s
        vzt = vz - g * s
        if zt - r > a:
            # above the plate's reach: jump to the (next) descending entry into it
            s_in = fall_time(zt - r - a, vzt, g)
            t = t + s_in
            s = t - t0
            zt = z + (vz - 0.5 * g * s) * s
            vzt = vz - g * s
        h = zt - r - a * math.sin(w * t)
        hp = vzt - a * w * math.cos(w * t)
        if h < H_TOL and hp < 0.0:
            return t, it, False
        hh = h if h > 0.0 else 0.0
        step = (hp + math.sqrt(hp * hp + 2.0 * M * hh)) / M
        t_new = t + step
        if t_new <= t:
            # the step is below the resolution of t: the contact is here, to round-off
            if hp < 0.0:
                return t, it, False
            t_new = t + (abs(t) + 1e-300) * 4.5e-16   # h = 0, h' >= 0: move on by ~2 ulp
        t = t_new
    return t, it, True


@kernel
def triangle_segment(t, per, speed):
    """End time and plate velocity of the triangle's linear piece containing t: rising on
    [k-1/4, k+1/4) periods, falling on [k+1/4, k+3/4)."""
    p = t / per
    k = math.floor(p + 0.25)
    if p + 0.25 - k < 0.5:
        return (k + 0.25) * per, speed
    return (k + 0.75) * per, -speed


@kernel
def plate_time_lin(z, vz, t, P, I):
    """Earliest contact with a plate that moves piecewise linearly (triangle, or static).

    The triangle is walked segment by segment; on each, the gap h0 + u s - g s^2/2 is a
    quadratic whose downward (larger) root is the contact if it falls inside the segment.
    Segment ends are tracked explicitly (never recomputed from a rounded phase)."""
    g = P[P_G]
    r = P[P_R]
    if I[I_DRIVE] == DRIVE_STATIC:
        return t + fall_time(z - r, vz, g)
    a = P[P_A]
    per = 2.0 * math.pi / P[P_OMEGA]
    speed = 4.0 * a / per
    t0 = t
    s = 0.0
    if z - r > a:                      # skip the flight above the plate's reach
        s = fall_time(z - r - a, vz, g)
    t = t0 + s
    t_end, vb = triangle_segment(t, per, speed)
    zb = plate_z(t, P, I)
    for _ in range(10000000):
        zt = z + (vz - 0.5 * g * s) * s
        vzt = vz - g * s
        h0 = zt - r - zb
        u = vzt - vb
        # h(s') = h0 + u s' - g s'^2/2 on this segment: the downward (larger) root
        if h0 <= 0.0 and u < 0.0:
            return t
        sc = fall_time(h0, u, g)
        if sc == INF and h0 < 0.0:     # below the plate beyond round-off: contact now
            return t
        if t + sc <= t_end:
            return t + sc
        # next segment: the plate turns at +-a
        t = t_end
        s = t - t0
        zb = a if vb > 0.0 else -a
        vb = -vb
        t_end = t_end + 0.5 * per
        zt = z + (vz - 0.5 * g * s) * s
        vzt = vz - g * s
        if zt - r > a and vzt > 0.0:   # left the plate's reach upwards: wait for the way down
            s = s + fall_time(zt - r - a, vzt, g)
            t = t0 + s
            t_end, vb = triangle_segment(t, per, speed)
            zb = plate_z(t, P, I)
    return INF


@kernel
def cell_index(cx, cy, cz, I):
    return (cz * I[I_NCX] + cy) * I[I_NCX] + cx


@kernel
def cell_coords(c, ncx):
    """(cx, cy, cz) of cell c: the inverse of cell_index. By two independent float divisions,
    not integer ones (slow, and dependent): (c + 0.5) / n lies at least 0.5 / n from an integer,
    far more than its rounding error for any cell count that fits memory, so the floor is exact."""
    h = c + 0.5
    cyz = int(h / ncx)                              # cz * ncx + cy
    cz = int(h / (ncx * ncx))
    return c - cyz * ncx, cyz - cz * ncx, cz


@inlined
def face_time(t, x, v, c, w, n, periodic, f0):
    """Crossing of the next face along an axis of cells [c w, (c + 1) w): (time, face), face f0
    below, f0 + 1 above; (inf, -1) if none (v = 0, or a side wall there). By selects and
    arithmetic, no branch: the sign of v is random."""
    up = np.int64(v > 0.0)
    vs = v if v != 0.0 else 1.0                     # (masked below; a zero divisor would raise)
    tt = t + max(((c + up) * w - x) / vs, 0.0)
    ok = (v != 0.0) & (periodic | (c != up * (n - 1))) & (tt < INF)   # 0 <= c < n
    return (tt if ok else INF), (f0 + up if ok else -1)


@inlined
def crossing_time(t, x, y, z, vx, vy, vz, cx, cy, cz, wx, wz, zbase, g, ncx, ncz, periodic):
    """Next cell-face crossing: (time, face) with faces x: 0/1, y: 2/3, z: 4/5 (lower/upper);
    of equal times the first in that order (x, y, z) wins."""
    best, face = face_time(t, x, vx, cx, wx, ncx, periodic, 0)
    tt, f = face_time(t, y, vy, cy, wx, ncx, periodic, 2)
    # the earlier of the two by arithmetic (opaque: LLVM would branch on the random tt < best)
    face += opaque(np.int64(tt < best)) * (f - face)
    best = min(best, tt)                            # = tt if tt < best else best
    zlo = zbase + cz * wz
    if periodic and g == 0.0:
        # rise_time's max(h, 0) before h / vz changes no bit of max(h / vz, 0)
        up = opaque(np.int64(vz > 0.0))
        vs = vz if vz != 0.0 else 1.0
        tt = t + max((zlo + up * wz - z) / vs, 0.0)
        tt = tt if vz != 0.0 else INF
        face += opaque(np.int64(tt < best)) * (4 + up - face)
        return min(best, tt), face
    if periodic or cz < ncz - 1:
        tt = t + rise_time(max(zlo + wz - z, 0.0), vz, g)
        if tt < best:
            best, face = tt, 5
    if periodic:
        if vz < 0.0:
            tt = t + max((zlo - z) / vz, 0.0)
            if tt < best:
                best, face = tt, 4
    elif cz > 0:
        tt = t + fall_time(z - zlo, vz, g)
        if tt < best:
            best, face = tt, 4
    return best, face


# predict's occupancy-mask bits (see there) of the cells to scan: all 27 (face -1), or the 9 of
# the layer beyond the face crossed (x faces 0/1: x cell 0/2, y: row 0/2, z: layer 0/2)
LAYER_MASK = np.array([sum(1 << ((a * 4 + b) * 4 + q) for a in range(3) for b in range(3) for q in range(3)
                           if f < 0 or (a, b, q)[2 - f // 2] == 2 * (f % 2)) for f in range(-1, 6)],
                      dtype=np.int64)


@inlined
def axis_cells(c, d0, d1, n, stride, L, periodic, scr_k, scr_f, base):
    """The neighbouring cell coordinates c + d0 .. c + d1 along one axis of n cells, wrapped if
    periodic (else those outside dropped): scr_k[base + m] = coordinate * stride, scr_f[base + m]
    the image shift of that cell. Returns how many."""
    m = 0
    for d in range(d0, d1 + 1):
        k = c + d
        sh = 0.0
        if periodic:
            if k < 0:
                k += n
                sh = L
            elif k >= n:
                k -= n
                sh = -L
        elif k < 0 or k >= n:
            continue
        scr_k[base + m] = k * stride
        scr_f[base + m] = sh
        m += 1
    return m


def predict_scratch():
    """predict's work arrays (see its docstring): allocated once per state (run.State.scratch) and
    passed to run_events and predict_all, which allocate nothing."""
    return np.empty(27, dtype=np.int64), np.empty(27, dtype=np.int64), np.empty(23, dtype=np.int64), np.empty(9)


@inlined
def predict(i, t, face, pos, vel, tp, ncoll, ev_t, coll_t, cross_t, cross_face, ev_type, ev_partner,
            ev_pcount, tree, tree_t, cell_of, cell_head, cell_next, cell_occ, plate_t, plate_n, P, I, C,
            scr_c, scr_s, scr_k, scr_f):
    """Schedule particle i's next collision (pair, wall, plate) and next cell crossing.

    scr_*: work arrays from predict_scratch (the first particles of the up to 27 occupied cells;
    their 27 image-shift codes; 9 wrapped cell offsets, 3 per axis, the entered cell's coordinates and
    the 9 rows' first cells at 12 + 4 a + b; 9 image shifts).

    face = -1: i's course changed; walls, plate and the 27 neighbouring cells are all checked.
    face = FACE_WALL: as -1, after a side wall, which changed no z: in a one-column box (no x or y
    faces) the crossing stands.
    face >= 0: i just entered the cell at coordinates scr_k[9:12] through that face; its course is
    unchanged, so its walls, plate and known pairs stand and only the 9 cells that became adjacent
    are scanned.
    Neighbours' events are left alone (see the module docstring)."""
    g = P[P_G]
    L = P[P_L]
    r = P[P_R]
    ncx = I[I_NCX]
    ncz = I[I_NCZ]
    M = I[I_M]
    periodic = I[I_PERIODIC] == 1
    di = t - tp[i]
    x = pos[i, 0] + vel[i, 0] * di
    y = pos[i, 1] + vel[i, 1] * di
    z = pos[i, 2] + (vel[i, 2] - 0.5 * g * di) * di
    vx = vel[i, 0]
    vy = vel[i, 1]
    vz = vel[i, 2] - g * di
    if face >= 0:
        cx, cy, cz = scr_k[9], scr_k[10], scr_k[11]   # the crossing computed them (no divisions)
    else:
        cx, cy, cz = cell_coords(cell_of[i], ncx)
    if not (face == FACE_WALL and ncx == 1):
        # (after a side wall in a one-column box the crossing, a z face's, stands: z is unchanged)
        cross_t[i], cross_face[i] = crossing_time(t, x, y, z, vx, vy, vz, cx, cy, cz, P[P_WX], P[P_WZ],
                                                  P[P_ZBASE], g, ncx, ncz, periodic)
    dx0, dx1, dy0, dy1, dz0, dz1 = -1, 1, -1, 1, -1, 1
    if face >= 0:
        best = coll_t[i]
        btype = ev_type[i]
        bpart = ev_partner[i]
        bcount = ev_pcount[i]
        if periodic:
            pass                                    # (LAYER_MASK picks the layer below)
        elif face == 0:
            dx1 = -1
        elif face == 1:
            dx0 = 1
        elif face == 2:
            dy1 = -1
        elif face == 3:
            dy0 = 1
        elif face == 4:
            dz1 = -1
        else:
            dz0 = 1
    else:
        best = INF
        btype = EV_NONE
        bpart = -1
        bcount = 0
        if not periodic:
            # -- side walls at x, y = r_p and L - r_p --
            if vx < 0.0:
                tt = t + max((r - x) / vx, 0.0)
                if tt < best:
                    best, btype, bpart = tt, EV_WALL, 0
            elif vx > 0.0:
                tt = t + max((L - r - x) / vx, 0.0)
                if tt < best:
                    best, btype, bpart = tt, EV_WALL, 1
            if vy < 0.0:
                tt = t + max((r - y) / vy, 0.0)
                if tt < best:
                    best, btype, bpart = tt, EV_WALL, 2
            elif vy > 0.0:
                tt = t + max((L - r - y) / vy, 0.0)
                if tt < best:
                    best, btype, bpart = tt, EV_WALL, 3
            # -- the plate (cached while v_z is unchanged) --
            #    a sine plate is searched only if it can come before the walls: not before i falls
            #    to the plate's reach, r_p + a (its search is costly; the triangle's is not: Fig. 4
            #    at N = 200 ran 0.98 times as fast with this test)
            stale = plate_n[i] != ncoll[i] or plate_t[i] < t
            later = (stale and I[I_DRIVE] == DRIVE_SINE and z - r > P[P_A]
                     and t + fall_time(z - r - P[P_A], vz, g) >= best)
            if stale and not later:
                if I[I_DRIVE] == DRIVE_SINE:
                    tt, nit, capped = plate_time_sine(z, vz, t, P, I[I_PLATE_CAP])
                    C[C_PLATE_ITER] += nit
                    if capped:
                        C[C_PLATE_CAP] += 1
                else:
                    tt = plate_time_lin(z, vz, t, P, I)
                plate_t[i] = tt
                plate_n[i] = ncoll[i]
            if not later and plate_t[i] < best:
                best, btype, bpart = plate_t[i], EV_PLATE, 0

    # -- pairs in the neighbouring cells --
    sig2 = 4.0 * r * r
    # 1) the occupied cells among the 27 (or 9); the wrap of each coordinate is done once, and
    #    each cell keeps the code of its periodic image shift
    nc1 = 0
    if periodic:
        # all 27 cells, by loops of constant trip counts (no exit on the random face to
        # mispredict); a crossing's 9 are then picked by a mask (same cells, same order)
        axis_cells(cx, -1, 1, ncx, 1, L, True, scr_k, scr_f, 0)
        axis_cells(cy, -1, 1, ncx, ncx, L, True, scr_k, scr_f, 3)
        axis_cells(cz, -1, 1, ncz, ncx * ncx, L, True, scr_k, scr_f, 6)
        xrun = scr_k[2] - scr_k[0] == 2
        occ = 0
        for a in range(3):
            for b in range(3):
                r = a * 4 + b
                rb = scr_k[6 + a] + scr_k[3 + b]
                scr_k[12 + r] = rb
                if xrun:
                    prefetch(cell_head, rb + scr_k[0])
                    occ |= np.int64(row_bits(rb + scr_k[0], 3, cell_occ) & np.uint64(7)) << (r * 4)
                else:
                    for q in range(3):
                        occ |= cell_occupied(rb + scr_k[q], cell_occ) << (r * 4 + q)
        occ &= LAYER_MASK[face + 1]
    elif ncx == 1:
        # one column (boxes up to N = 100): the cells are the layers cz - 1 .. cz + 1 (a crossing's
        # new one alone), in the order the mask below would take them; a tenth of Fig. 1a's loop
        occ = 0
        scr_f[0] = 0.0
        scr_f[3] = 0.0
        scr_f[6] = 0.0
        for zc in range(max(cz + dz0, 0), min(cz + dz1, ncz - 1) + 1):
            jh = cell_head[zc]
            if jh >= 0:
                scr_c[nc1] = jh
                scr_s[nc1] = 0
                nc1 += 1
    else:
        nxc = axis_cells(cx, dx0, dx1, ncx, 1, L, periodic, scr_k, scr_f, 0)
        nyc = axis_cells(cy, dy0, dy1, ncx, ncx, L, periodic, scr_k, scr_f, 3)
        nzc = axis_cells(cz, dz0, dz1, ncz, ncx * ncx, L, periodic, scr_k, scr_f, 6)
        #    as bits of a mask, bit (a * 4 + b) * 4 + q for x cell q of row (a, b) (the code of its
        #    image shift); unless the x cells wrap, a row's cells are consecutive: one bitmap read
        xrun = nxc > 0 and scr_k[nxc - 1] - scr_k[0] == nxc - 1
        xmask = np.uint64((1 << nxc) - 1)
        occ = 0
        for a in range(nzc):
            for b in range(nyc):
                r = a * 4 + b
                rb = scr_k[6 + a] + scr_k[3 + b]
                scr_k[12 + r] = rb
                if xrun:
                    prefetch(cell_head, rb + scr_k[0])  # the row's heads (one line, mostly) load meanwhile
                    occ |= np.int64(row_bits(rb + scr_k[0], nxc, cell_occ) & xmask) << (r * 4)
                else:
                    for q in range(nxc):
                        occ |= cell_occupied(rb + scr_k[q], cell_occ) << (r * 4 + q)
    # 2) their first particles, fetched together so that the misses overlap instead of queueing
    #    (a pair test reads only their first cache line: pos, vel, tp, cell_next, ncoll; RECORD)
    nc = nc1
    while occ != 0:
        code = ctz(occ)
        occ &= occ - 1
        j = cell_head[scr_k[12 + (code >> 2)] + scr_k[code & 3]]
        scr_c[nc] = j
        scr_s[nc] = code
        nc += 1
        prefetch(tp, j)
    # 3) the pair tests
    for q in range(nc):
        j = scr_c[q]
        code = scr_s[q]
        shx = scr_f[code & 3]
        shy = scr_f[3 + ((code >> 2) & 3)]
        shz = scr_f[6 + (code >> 4)]
        while j >= 0:
            if j != i:
                dj = t - tp[j]
                ux = vx - vel[j, 0]
                uy = vy - vel[j, 1]
                uz = vz - (vel[j, 2] - g * dj)
                rx = x - (pos[j, 0] + vel[j, 0] * dj) + shx
                ry = y - (pos[j, 1] + vel[j, 1] * dj) + shy
                rz = z - (pos[j, 2] + (vel[j, 2] - 0.5 * g * dj) * dj) + shz
                tt = contact_time(t, rx, ry, rz, ux, uy, uz, sig2)
                if tt < best:
                    best, btype, bpart, bcount = tt, EV_PAIR, j, ncoll[j]
            j = cell_next[j]

    coll_t[i] = best
    ev_type[i] = btype
    ev_partner[i] = bpart
    ev_pcount[i] = bcount
    tree_set(i, min(best, cross_t[i]), ev_t, tree, tree_t, M)


# =============================================================================================
# event calendar: tournament tree
# =============================================================================================
@kernel
def level_start(size):
    """Index of the first node of the tree level with `size` nodes: the root (size 1) at 1, then
    the levels of 8, 64, ... nodes one after the other from index 8, each at a multiple of 8."""
    return 1 if size == 1 else 8 + (size - 8) // 7


def tree_size(M):
    """Length of the tree arrays for M = 8^D slots: where a level of M nodes would start, i.e.
    just past the bottom level of M/8 nodes (the slots themselves are ev_t)."""
    return level_start(M)


@kernel
def match(ta, ia, tb, ib):
    """The earlier of two (time, index) entries, ties to the first; written as selects, not
    branches (the times arrive in random order, so a branch would mispredict half the time)."""
    b = tb < ta
    return (tb if b else ta), (ib if b else ia)


@kernel
def argmin8(a, g):
    """(c, a[g + c]) for the earliest of a[g], ..., a[g + 7], ties to the lowest c: a knockout
    of depth 3."""
    m01, i01 = match(a[g], 0, a[g + 1], 1)
    m23, i23 = match(a[g + 2], 2, a[g + 3], 3)
    m45, i45 = match(a[g + 4], 4, a[g + 5], 5)
    m67, i67 = match(a[g + 6], 6, a[g + 7], 7)
    m03, i03 = match(m01, i01, m23, i23)
    m47, i47 = match(m45, i45, m67, i67)
    m, c = match(m03, i03, m47, i47)
    return c, m


@inlined
def tree_update(s, ev_t, tree, tree_t, M):
    """Slot s's time changed: replay the matches on its path to the root. A node holds the
    winner of its 8 children (the slot with the earliest time, ties to the lower slot) and that
    time; the children of a node lie side by side, so a match reads one cache line. Once a node
    comes out unchanged, nothing above it can change, so stop there."""
    g = s & -8                                      # the 8 slots below s's bottom node
    c, bt = argmin8(ev_t, g)
    w = g + c
    size = M >> 3                                   # nodes on the current level
    k = s >> 3                                      # the node's index on its level
    off = level_start(size)
    while True:
        idx = off + k
        if tree[idx] == w and tree_t[idx] == bt:
            return
        tree[idx] = w
        tree_t[idx] = bt
        if size == 1:
            return
        g = off + (k & -8)                          # k and its 7 siblings
        size >>= 3
        k >>= 3
        off = level_start(size)
        c, bt = argmin8(tree_t, g)
        w = tree[g + c]


@inlined
def tree_lower(s, ev_t, tree, tree_t, M):
    """Slot s's time fell (or stayed): only s can win where it did not, so walk up while it
    wins, with no matches replayed (the nodes end as tree_update would leave them)."""
    ts = ev_t[s]
    size = M >> 3
    k = s >> 3
    while True:
        idx = level_start(size) + k
        w = tree[idx]
        if w != s:
            tw = tree_t[idx]
            if not (ts < tw or (ts == tw and s < w)):
                return
            tree[idx] = s
        tree_t[idx] = ts
        if size == 1:
            return
        size >>= 3
        k >>= 3


@inlined
def tree_set(s, ts, ev_t, tree, tree_t, M):
    """ev_t[s] = ts, and the tree updated: by tree_lower if the time fell or stayed, else by
    tree_update."""
    lower = ts <= ev_t[s]
    ev_t[s] = ts
    if lower:
        tree_lower(s, ev_t, tree, tree_t, M)
    else:
        tree_update(s, ev_t, tree, tree_t, M)


@kernel
def tree_build(ev_t, tree, tree_t, M):
    """All nodes from the slot times (every node starts empty, then each bottom group is
    replayed; an update keeps every node it touches consistent with its children)."""
    for k in range(tree.shape[0]):
        tree[k] = -1
        tree_t[k] = INF
    for g in range(0, M, 8):
        tree_update(g, ev_t, tree, tree_t, M)


# =============================================================================================
# cell lists
# =============================================================================================
@inlined
def cell_remove(i, cell_of, cell_head, cell_next, cell_prev, cell_occ):
    c = cell_of[i]
    p = cell_prev[i]
    n = cell_next[i]
    if p >= 0:
        cell_next[p] = n
    else:
        cell_head[c] = n
        if n < 0:
            cell_occ[c >> 6] &= ~(np.uint64(1) << np.uint64(c & 63))    # the cell is now empty
    if n >= 0:
        cell_prev[n] = p
    cell_of[i] = -1


@inlined
def cell_insert(i, c, cell_of, cell_head, cell_next, cell_prev, cell_occ):
    h = cell_head[c]
    cell_next[i] = h
    cell_prev[i] = -1
    if h >= 0:
        cell_prev[h] = i
    else:
        cell_occ[c >> 6] |= np.uint64(1) << np.uint64(c & 63)           # the cell is now occupied
    cell_head[c] = i
    cell_of[i] = c


@inlined
def cell_occupied(c, cell_occ):
    """1 if cell c holds a particle, else 0 (one bit per cell: 64 cells per word, so the whole
    map stays in cache while the heads, 32 times larger, would not)."""
    return np.int64((cell_occ[c >> 6] >> np.uint64(c & 63)) & np.uint64(1))


@inlined
def row_bits(c0, n, cell_occ):
    """Occupancy bits of cells c0 .. c0 + n - 1 (n <= 3), bit q for cell c0 + q."""
    o = np.uint64(c0 & 63)
    w = c0 >> 6
    v = cell_occ[w] >> o
    if (c0 + n - 1) >> 6 != w:                        # the run continues in the next word
        v |= cell_occ[w + 1] << (np.uint64(64) - o)
    return v


@kernel
def cell_of_position(x, y, z, P, I):
    ncx = I[I_NCX]
    ncz = I[I_NCZ]
    cx = min(max(int(math.floor(x / P[P_WX])), 0), ncx - 1)
    cy = min(max(int(math.floor(y / P[P_WX])), 0), ncx - 1)
    cz = min(max(int(math.floor((z - P[P_ZBASE]) / P[P_WZ])), 0), ncz - 1)
    return cell_index(cx, cy, cz, I)


# =============================================================================================
# sampling (at regular times, never at events)
# =============================================================================================
@inlined
def profile_add(prof, z, zmin, dz, nzb, vx2, vy2, vz2, vz):
    """One particle into its height bin of the profiles (all, and falling ones)."""
    b = int(math.floor((z - zmin) / dz))
    if 0 <= b < nzb:
        prof[b, PR_N] += 1.0
        prof[b, PR_VX2] += vx2
        prof[b, PR_VY2] += vy2
        prof[b, PR_VZ2] += vz2
        if vz < 0.0:
            prof[b, PR_ND] += 1.0
            prof[b, PR_VX2D] += vx2
            prof[b, PR_VY2D] += vy2
            prof[b, PR_VZ2D] += vz2


@kernel
def take_sample(t, k, row, pos, vel, tp, P, I, S, acc, prof, hist):
    """A sample tick at time t: profiles and histograms always; row k of S only if ``row``."""
    N = I[I_N]
    g = P[P_G]
    sx = 0.0
    sy = 0.0
    sz = 0.0
    etot = 0.0
    nzb = I[I_NZB]
    nhb = I[I_NHB]
    prof_on = I[I_PROF] == 1          # locals: prof's stores could alias I and P for the compiler
    hist_on = I[I_HIST] == 1
    zmin = P[P_ZMIN]
    dz = P[P_DZ]
    hzlo = P[P_HZLO]
    hzhi = P[P_HZHI]
    vm = P[P_HVMAX]
    if prof_on and not row and not hist_on:
        # a tick between rows, profiles only (most ticks: a quarter less time than the full loop)
        for i in range(N):
            d = t - tp[i]
            vz = vel[i, 2] - g * d
            profile_add(prof, pos[i, 2] + (vel[i, 2] - 0.5 * g * d) * d, zmin, dz, nzb,
                        vel[i, 0] * vel[i, 0], vel[i, 1] * vel[i, 1], vz * vz, vz)
        return
    for i in range(N):
        d = t - tp[i]
        vx = vel[i, 0]
        vy = vel[i, 1]
        vz = vel[i, 2] - g * d
        z = pos[i, 2] + (vel[i, 2] - 0.5 * g * d) * d
        vx2 = vx * vx
        vy2 = vy * vy
        vz2 = vz * vz
        sx += vx2
        sy += vy2
        sz += vz2
        etot += 0.5 * (vx2 + vy2 + vz2) + g * z
        if prof_on:
            profile_add(prof, z, zmin, dz, nzb, vx2, vy2, vz2, vz)
        if hist_on and hzlo <= z < hzhi:
            for q in range(3):
                v = vx if q == 0 else (vy if q == 1 else vz)
                bb = int(math.floor((v + vm) / (2.0 * vm) * nhb))
                if bb < 0:
                    hist[q, nhb] += 1.0          # underflow
                elif bb >= nhb:
                    hist[q, nhb + 1] += 1.0      # overflow
                else:
                    hist[q, bb] += 1.0
    if not row:
        return
    S[k, S_TX] = sx / N
    S[k, S_TY] = sy / N
    S[k, S_TZ] = sz / N
    S[k, S_ETOT] = etot
    S[k, S_EIN] = acc[A_EIN]
    S[k, S_EPP] = acc[A_EPP]
    S[k, S_EW] = acc[A_EW]
    S[k, S_EZ] = acc[A_EZ]
    S[k, S_NPP] = acc[A_NPP]
    S[k, S_VIR] = acc[A_VIR]
    S[k, S_NPL] = acc[A_NPL]
    S[k, S_DPPL] = acc[A_DPPL]
    S[k, S_NW] = acc[A_NW]
    for q in range(NA_SAMPLE):
        acc[q] = 0.0


@inlined
def plate_snap(i, t, pos, P, I, C, acc):
    """Put particle i (at time t) exactly onto the plate. The gap it had is round-off when the
    contact time is right; its largest |value| is kept with its sign in acc[A_SNAP] (an error of
    either sign shows there), and a gap below -1e-12 m is also counted in C[C_PLATE_FIX]."""
    zb = plate_z(t, P, I)
    snap = pos[i, 2] - P[P_R] - zb
    if snap < -1e-12:
        C[C_PLATE_FIX] += 1
    if abs(snap) > abs(acc[A_SNAP]):
        acc[A_SNAP] = snap
    pos[i, 2] = zb + P[P_R]


# =============================================================================================
# the event loop
# =============================================================================================
@inlined
def on_records(base, ary, off):
    """Whether ary is the field at byte offset off of base's records (what record_view assumes)."""
    return ary.ctypes.data - base.ctypes.data == off and ary.strides[0] == REC_SIZE


@kernel
def run_events(n_samples, pos, vel, tp, tlast, ncoll, ev_t, coll_t, cross_t, cross_face, ev_type,
               ev_partner, ev_pcount, tree, tree_t, cell_of, cell_head, cell_next, cell_prev, cell_occ,
               plate_t, plate_n, P, I, C, scr_c, scr_s, scr_k, scr_f, S, acc, prof, hist, max_events):
    """Process events until n_samples more rows of S have been taken (a row every I[I_SUB] sample
    ticks), or max_events events have been processed (so a caller can bound the CPU time of one
    call); returns the rows taken."""
    # every per-slot field is a view into pos's records (run.make_state): index them as such
    if not (on_records(pos, pos, 0) and on_records(pos, vel, R_VEL) and on_records(pos, tp, R_TP)
            and on_records(pos, tlast, R_TLAST) and on_records(pos, ncoll, R_NCOLL)
            and on_records(pos, coll_t, R_COLL_T) and on_records(pos, cross_t, R_CROSS_T)
            and on_records(pos, cross_face, R_CROSS_FACE) and on_records(pos, ev_type, R_EV_TYPE)
            and on_records(pos, ev_partner, R_EV_PARTNER) and on_records(pos, ev_pcount, R_EV_PCOUNT)
            and on_records(pos, cell_of, R_CELL_OF) and on_records(pos, cell_next, R_CELL_NEXT)
            and on_records(pos, cell_prev, R_CELL_PREV) and on_records(pos, plate_t, R_PLATE_T)
            and on_records(pos, plate_n, R_PLATE_N) and pos.strides[1] == 8 and vel.strides[1] == 8):
        raise ValueError("run_events: the particle fields must be views of one RECORD array")
    vel = record_view(pos, vel, R_VEL)
    tp = record_view(pos, tp, R_TP)
    tlast = record_view(pos, tlast, R_TLAST)
    ncoll = record_view(pos, ncoll, R_NCOLL)
    coll_t = record_view(pos, coll_t, R_COLL_T)
    cross_t = record_view(pos, cross_t, R_CROSS_T)
    cross_face = record_view(pos, cross_face, R_CROSS_FACE)
    ev_type = record_view(pos, ev_type, R_EV_TYPE)
    ev_partner = record_view(pos, ev_partner, R_EV_PARTNER)
    ev_pcount = record_view(pos, ev_pcount, R_EV_PCOUNT)
    cell_of = record_view(pos, cell_of, R_CELL_OF)
    cell_next = record_view(pos, cell_next, R_CELL_NEXT)
    cell_prev = record_view(pos, cell_prev, R_CELL_PREV)
    plate_t = record_view(pos, plate_t, R_PLATE_T)
    plate_n = record_view(pos, plate_n, R_PLATE_N)
    pos = record_view(pos, pos, 0)
    N = I[I_N]
    M = I[I_M]
    L = P[P_L]
    ep = P[P_EP]
    ew = P[P_EW]
    tc = P[P_TC]
    periodic = I[I_PERIODIC] == 1
    ncx = I[I_NCX]
    ncz = I[I_NCZ]
    budget = I[I_BUDGET] == 1
    # above 4096 slots the records (128 B each) outgrow L2 and hiding the next event's misses pays
    # for the extra tree work; below, they stay cached
    pipelined = M > 4096
    k = 0
    n_ev = 0
    while k < n_samples and n_ev < max_events:
        s = tree[1]
        t = tree_t[1]                                  # = ev_t[s], without waiting for s
        prefetch(tp, s)                                # s's first line, while its second decides the kind
        C[C_EVENTS] += 1
        n_ev += 1
        if s == N:                                     # ---- sample
            I[I_SUBK] += 1
            row = I[I_SUBK] >= I[I_SUB]
            take_sample(t, k, row, pos, vel, tp, P, I, S, acc, prof, hist)
            if row:
                I[I_SUBK] = 0
                k += 1
            I[I_KS] += 1
            C[C_SAMPLES] += 1
            ev_t[N] = P[P_T0S] + I[I_KS] * P[P_DT]
            tree_update(N, ev_t, tree, tree_t, M)
            continue
        i = s
        if pipelined:
            # take i out of the calendar (predict puts it back): the root is then the next event
            # unless i's or a neighbour's new one comes first, and its lines load meanwhile
            ev_t[i] = INF
            tree_update(i, ev_t, tree, tree_t, M)
            prefetch(tp, tree[1])
            prefetch(coll_t, tree[1])
        typ = EV_CELL if cross_t[i] <= coll_t[i] and cross_t[i] < INF else ev_type[i]
        j = -1                                         # the partner, after a pair collision
        face = -1                                      # the face crossed, after a cell crossing
        if typ == EV_PAIR and ncoll[ev_partner[i]] != ev_pcount[i]:
            C[C_INVALID] += 1                          # ---- stale pair event (the partner collided
                                                       # since): re-predict i, whose course stands
        elif typ == EV_PAIR:                           # ---- pair collision
            j = ev_partner[i]
            if pipelined:
                ev_t[j] = INF                          # out too (the root was mostly j itself)
                tree_update(j, ev_t, tree, tree_t, M)
                prefetch(tp, tree[1])
                prefetch(coll_t, tree[1])
            advance(i, t, pos, vel, tp, P)
            advance(j, t, pos, vel, tp, P)
            e = ep
            if e < 1.0 and (t - tlast[i] < tc or t - tlast[j] < tc):
                e = 1.0                                # TC guard against inelastic collapse
                C[C_GUARD_TC] += 1
            dE, qz, vir = collide_pair(i, j, e, pos, vel, L, periodic)
            acc[A_NPP] += 1.0
            acc[A_VIR] += vir
            if budget:
                acc[A_EPP] += dE
                acc[A_EZ] += qz
            ncoll[i] += 1
            ncoll[j] += 1
            tlast[i] = t
            tlast[j] = t
            C[C_PP] += 1
        elif typ == EV_CELL:                           # ---- cell crossing
            face = cross_face[i]
            cx, cy, cz = cell_coords(cell_of[i], ncx)
            if face == 0:
                cx -= 1
            elif face == 1:
                cx += 1
            elif face == 2:
                cy -= 1
            elif face == 3:
                cy += 1
            elif face == 4:
                cz -= 1
            else:
                cz += 1
            if periodic:
                advance(i, t, pos, vel, tp, P)
                if cx < 0:
                    cx += ncx
                    pos[i, 0] += L
                elif cx >= ncx:
                    cx -= ncx
                    pos[i, 0] -= L
                if cy < 0:
                    cy += ncx
                    pos[i, 1] += L
                elif cy >= ncx:
                    cy -= ncx
                    pos[i, 1] -= L
                if cz < 0:
                    cz += ncz
                    pos[i, 2] += L
                elif cz >= ncz:
                    cz -= ncz
                    pos[i, 2] -= L
            cell_remove(i, cell_of, cell_head, cell_next, cell_prev, cell_occ)
            cell_insert(i, cell_index(cx, cy, cz, I), cell_of, cell_head, cell_next, cell_prev, cell_occ)
            scr_k[9] = cx                              # for predict (see its docstring)
            scr_k[10] = cy
            scr_k[11] = cz
            C[C_CELL] += 1
        elif typ == EV_WALL:                           # ---- side wall
            # Only the normal component changes. The particle is NOT advanced: its vertical
            # parabola (and the plate time predicted from it) must stay bit-identical, so the
            # normal coordinate is re-anchored at the particle's own clock instead, with the new
            # velocity: x(tp) = x_wall(t) - v' (t - tp).
            ax = ev_partner[i] // 2                    # 0: x, 1: y
            v0 = vel[i, ax]
            e = ew
            if e < 1.0 and t - tlast[i] < tc:
                e = 1.0
                C[C_GUARD_TC] += 1
            xw = pos[i, ax] + v0 * (t - tp[i])
            vel[i, ax] = collide_wall(v0, e)
            pos[i, ax] = xw - vel[i, ax] * (t - tp[i])
            if budget:
                acc[A_EW] += 0.5 * (v0 * v0 - vel[i, ax] * vel[i, ax])
                acc[A_NW] += 1.0
            if plate_n[i] == ncoll[i]:
                plate_n[i] += 1                        # v_z unchanged: plate time still valid
            ncoll[i] += 1
            tlast[i] = t
            C[C_WALL] += 1
            face = FACE_WALL
        elif typ == EV_PLATE:                          # ---- vibrating bottom
            advance(i, t, pos, vel, tp, P)
            plate_snap(i, t, pos, P, I, C, acc)
            vb = plate_v(t, P, I)
            v0 = vel[i, 2]
            v1 = collide_plate(v0, vb, P[P_VSTICK])
            if v1 != 2.0 * vb - v0:
                C[C_GUARD_STICK] += 1                   # sticking guard acted
            vel[i, 2] = v1
            if budget:
                acc[A_EIN] += 0.5 * (v1 * v1 - v0 * v0)
                acc[A_NPL] += 1.0
                acc[A_DPPL] += v1 - v0
            ncoll[i] += 1
            tlast[i] = t
            C[C_PLATE] += 1
        else:                                          # no event left for i (cannot happen
            ev_t[i] = INF                              # with gravity; safe for static gas)
            coll_t[i] = INF
            cross_t[i] = INF
            tree_update(i, ev_t, tree, tree_t, M)
            continue
        # ---- reschedule i (and j after a pair collision): predict is inlined here (a call would
        # pass its 26 arrays field by field on every event; predict_all is its other call site)
        for q in range(2 if j >= 0 else 1):
            predict(i if q == 0 else j, t, face, pos, vel, tp, ncoll, ev_t, coll_t, cross_t, cross_face,
                    ev_type, ev_partner, ev_pcount, tree, tree_t, cell_of, cell_head, cell_next, cell_occ, plate_t,
                    plate_n, P, I, C, scr_c, scr_s, scr_k, scr_f)
    return k


@kernel
def predict_all(t, pos, vel, tp, ncoll, ev_t, coll_t, cross_t, cross_face, ev_type, ev_partner,
                ev_pcount, tree, tree_t, cell_of, cell_head, cell_next, cell_occ, plate_t, plate_n, P, I, C,
                scr_c, scr_s, scr_k, scr_f):
    for i in range(I[I_N]):
        ev_t[i] = INF
        coll_t[i] = INF
        cross_t[i] = INF
    tree_build(ev_t, tree, tree_t, I[I_M])
    for i in range(I[I_N]):
        predict(i, t, -1, pos, vel, tp, ncoll, ev_t, coll_t, cross_t, cross_face, ev_type, ev_partner,
                ev_pcount, tree, tree_t, cell_of, cell_head, cell_next, cell_occ, plate_t, plate_n, P, I, C, scr_c, scr_s, scr_k,
                scr_f)


@kernel
def synchronise(t, pos, vel, tp, N, P):
    for i in range(N):
        advance(i, t, pos, vel, tp, P)


@kernel
def rebase(shift, tp, tlast, ev_t, coll_t, cross_t, plate_t, tree_t, P):
    """Subtract ``shift`` (a whole number of plate periods) from every clock, so that times, and
    with them the plate phase w t, keep full precision in long runs. Event order is unchanged."""
    for i in range(tp.shape[0]):
        tp[i] -= shift
        tlast[i] -= shift
        plate_t[i] -= shift
    for s in range(ev_t.shape[0]):
        ev_t[s] -= shift
        coll_t[s] -= shift
        cross_t[s] -= shift
    for k in range(tree_t.shape[0]):
        tree_t[k] -= shift
    P[P_T0S] -= shift
