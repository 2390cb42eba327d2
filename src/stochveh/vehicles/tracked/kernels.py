"""Numba kernel of the tracked half-vehicle: the whole fixed-step time loop over plain arrays.

Planar multibody model (x forward, z up, angles counter-clockwise, SI). Every body is a rigid
planar body with state (x, z, theta) of its centre of mass; all interactions are force elements,
so the mass matrix is diagonal and the integrator is explicit (symplectic Euler):

    u_{n+1} = u_n + dt M^-1 F(q_n, u_n, t_n)        q_{n+1} = q_n + dt u_{n+1}

Bodies (rows of ``q``): 0 hull (with sprocket and support-roller masses), 1..5 road arms (each
with its road wheel's mass at the axle), 6 idler arm (with the idler's mass), 7.. track shoes.
Wheel, idler and roller spins are separate 1-DOF states (``spin``: inertia, angle, rate): a
frictionless bearing passes the contact force to the carrying body at the axle and the contact
moment about the axle to the spin. The sprocket turns with the hull plus a prescribed relative
angle phi(t); its polar inertia I_s is part of the hull's, and the hull feels -I_s phi''.

Force elements
    Bushing between shoe i (front pin frame i_f) and shoe j = i+1 (rear pin frame j_f), thesis
    Eqs. 5.1-5.2 in the plane: r = j_f - i_f, r' = its time derivative, both resolved in shoe j's
    body axes (longitudinal l, normal n); dtheta = theta_j - theta_i - Theta (Theta: zero-torque
    relative angle)

        Q_l = -(K_l r_l + C_l r'_l),  Q_n = -(K_n r_n + C_n r'_n),  Q_0 = -(K_0 dtheta + C_0 dtheta')

    on shoe j at j_f, equal and opposite on shoe i at i_f (the restoring sign is written
    explicitly; Eq. 5.2 in the thesis leaves it implicit).
    Penalty contact, thesis Eq. 5.3 with penetration d >= 0 and its rate d' (> 0 approaching):

        F_n = max(0, K d^e + c_step(d) d'),  c_step = c_max s^2 (3 - 2 s), s = min(d / d_max, 1)

    (the thesis writes "- c d'" for the rate of the separation distance; same law). Friction on
    rolling elements and sprocket teeth is smoothed Coulomb, F_t = -mu F_n v_t / sqrt(v_t^2 + v_s^2).
    Rigid ground: Eq. 5.3 per ground-face point plus an elastic-plastic tangential spring
    (stiffness k_t, damping c_t, capped at mu F_n: true sticking, no creep). Soft soil: the soil
    library's force element (``stochveh.terrain.soil.kernels.patch_forces``: Bekker Eq. 2.8,
    unloading/reloading Eqs. 2.12-2.13, Janosi-Hanamoto Eq. 2.10 with the shear displacement of
    each ground-face point carried by the shoe).
    Road arms and idler arm: compliant revolute joints (isotropic spring-damper between the hull
    point and the arm point); torsion bars tau = -k (alpha - alpha_free) - c alpha'; tensioner: a
    preloaded linear spring between a hull point and the idler axle, f = F_pre + k (L_0 - L) - c L'
    (compression positive).
    Sprocket teeth vs shoe pins: each of the N teeth is a circle of radius r_t centred at radius
    R_t = R_a - r_t, half a tooth pitch from the seats; the root is the disc of radius
    r_p - r_pin, so a seated pin rests on it on the pitch circle r_p between two teeth. A pin
    meets its root and the two teeth on either side (convex circle-circle contacts): driving
    loads push it along the line of centres (a pressure angle set by R_t), and a pin resting on a
    rounded tip slides off into a seat instead of riding the tips.

Broad phase: the rolling elements and the sprocket are binned along the hull's x axis every
step (a few elements); each shoe tests only the elements of its bin, so the narrow-phase work
grows with the number of near contacts, not with shoes x elements.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ...terrain.soil.kernels import INFO_Z0, NOUT, OUT_FX, OUT_FZ, OUT_P, patch_forces

# -- parameter vector layout ------------------------------------------------------------------
P_G = 0  # gravity [m/s^2]
P_PITCH = 1  # shoe pitch p [m]
P_PIN_R = 2  # pin radius [m]
P_FACE_H = 3  # inner face height above the pin line h_i [m]
P_FACE_HALF = 4  # half length of the inner face [m]
P_GD = 5  # ground face depth below the pin line [m]
P_GHALF = 6  # half length of the ground face [m]
P_NGP = 7  # ground-face sample points per shoe
P_WIDTH = 8  # shoe width b [m]
P_BK_L = 9  # bushing K_l [N/m]
P_BK_N = 10  # bushing K_n [N/m]
P_BC_L = 11  # bushing C_l [N s/m]
P_BC_N = 12  # bushing C_n [N s/m]
P_BK_R = 13  # bushing K_0 [N m/rad]
P_BC_R = 14  # bushing C_0 [N m s/rad]
P_B_TH0 = 15  # zero-torque relative angle Theta [rad]
P_TEETH = 16  # number of sprocket teeth
P_SPR_RA = 17  # addendum radius [m]
P_SPR_RT = 18  # tooth radius r_t [m] (each tooth flank/tip is a circle)
P_SPR_RTC = 19  # radius of the tooth centres R_t = R_a - r_t [m]
P_SPR_I = 20  # sprocket polar inertia [kg m^2]
P_SPR_LX = 21  # sprocket axle in the hull body frame [m]
P_SPR_LZ = 22
P_SPR_PHI0 = 23  # sprocket angle relative to the hull at t = 0 [rad]
P_CW = 24  # wheel/idler/roller contact: K, e, c_max, d_max, mu, v_s (6 entries)
P_CS = 30  # sprocket tooth contact: K, e, c_max, d_max, mu, v_s
P_CG = 36  # ground contact per point: K, e, c_max, d_max, k_t, c_t
P_JK = 42  # joint stiffness [N/m]
P_JC = 43  # joint damping [N s/m]
P_T_PRE = 44  # tensioner preload [N]
P_T_K = 45  # tensioner rate [N/m]
P_T_C = 46  # tensioner damping [N s/m]
P_T_L0 = 47  # tensioner length at which the force equals the preload [m]
P_T_HX = 48  # tensioner hull point (hull body frame) [m]
P_T_HZ = 49
P_T_BODY = 50  # body carrying the other end (idler arm)
P_T_BX = 51  # its local point [m]
P_T_BZ = 52
P_W_MAX = 53  # sprocket speed target [rad/s] (forward drive positive)
P_RAMP = 54  # ramp time [s] (cubic step)
P_SETTLE = 55  # settling damping rate alpha [1/s] (mass-proportional, settle phase only)
P_DRAWBAR = 56  # drawbar pull on the hull [N], acting backwards at the hull CG
P_GMODE = 57  # ground: 0 none, 1 rigid, 2 soil
P_GX0 = 58  # x of the first rigid-ground sample [m]
P_GDX = 59  # spacing of the rigid-ground samples [m]
P_MU = 60  # rigid-ground Coulomb coefficient
P_SEL = 61  # selected shoe index
P_BIN_X0 = 62  # broad phase: first bin edge (hull frame, from the hull CG) [m]
P_BIN_W = 63  # bin width [m]
P_NBIN = 64  # number of bins
P_ARM_DESIGN = 65  # road-arm angle relative to the hull at design [rad]
P_IDLER0 = 66  # idler-arm angle relative to the hull at assembly [rad]
P_BREAK = 67  # bushing deflection beyond which the chain counts as broken [m]
P_SPR_RROOT = 68  # root radius r_p - r_pin [m]: a seated pin rests on it at the pitch circle
NP = 69

# -- rolling-element rows (``circ``) ---------------------------------------------------------
C_BODY = 0
C_LX = 1
C_LZ = 2
C_R = 3
C_SPIN = 4
C_SET = 5
NCIRC = 6

# -- joint rows (``joint``) -------------------------------------------------------------------
J_A = 0
J_AX = 1
J_AZ = 2
J_B = 3
J_BX = 4
J_BZ = 5
J_KR = 6
J_CR = 7
J_FREE = 8
J_TQ = 9
NJOINT = 10

# -- span measuring points (``spans`` rows) ---------------------------------------------------------
SPAN_TOP_FRONT = 0  # sprocket -> roller
SPAN_TOP_REAR = 1  # roller -> idler
SPAN_BOTTOM_FRONT = 2  # road wheel 1 -> sprocket
SPAN_BOTTOM_REAR = 3  # idler -> road wheel 5

SHOE0 = 7

# -- output channels (rows of ``out``; order of model.CHANNELS) -------------------------------------
CH_VX = 0
CH_X = 1
CH_Z = 2
CH_PITCH = 3
CH_VZ = 4
CH_SPR_W = 5
CH_SPR_T = 6
CH_TENS = 7
CH_SPAN = 8  # 4 spans
CH_ARM = 12  # 5 road arms
CH_IDLER = 17
CH_BFX = 18
CH_BFZ = 19
CH_BF = 20
CH_SINK = 21
CH_SFN = 22
CH_SFT = 23
CH_GN = 24
CH_GT = 25
CH_GS = 26
CH_JOINT = 27  # 5 road arms x (x, z): joint force on the hull at each arm pivot, hull axes
NCH = 37

# -- per-evaluation diagnostics ---------------------------------------------------------------------
D_TOOTH = 0  # moment of the pin forces on the sprocket about its axle [N m] (counter-clockwise)
D_TENS = 1  # tensioner force [N]
D_GN = 2  # total vertical ground force on the shoes [N]
D_GT = 3  # total horizontal ground force on the shoes [N]
D_SFN = 4  # selected shoe: vertical ground force [N]
D_SFT = 5  # selected shoe: horizontal ground force [N]
D_SINK = 6  # selected shoe: sinkage of its ground-face centre [m]
D_PHIDD = 7  # prescribed sprocket angular acceleration [rad/s^2]
D_PHID = 8  # prescribed sprocket rate relative to the hull [rad/s]
D_STRETCH = 9  # largest bushing deflection [m]
D_GS = 10  # total horizontal component of the soil's shear forces on the shoes (gross thrust) [N]
D_JOINT = 11  # 5 road arms x (x, z): force of the hull on the arm at its compliant joint, world [N]
ND = 21

STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_CHAIN_BROKEN = 2  # a bushing stretched past P_BREAK
STATUS_ROLLOVER = 3  # hull pitch beyond 1.2 rad

TWO_PI = 2.0 * math.pi


@numba.njit(cache=True, inline="always")
def _cstep(d, c_max, d_max):
    """Damping coefficient of Eq. 5.3: cubic step from 0 at d = 0 to c_max at d = d_max."""
    if d >= d_max:
        return c_max
    s = d / d_max
    return c_max * s * s * (3.0 - 2.0 * s)


@numba.njit(cache=True, inline="always")
def _penalty(d, d_rate, k, e, c_max, d_max):
    """Normal force of Eq. 5.3 (clipped at zero: contacts only push)."""
    f = k * d**e + _cstep(d, c_max, d_max) * d_rate
    return f if f > 0.0 else 0.0


@numba.njit(cache=True, inline="always")
def _wrap(a):
    return a - TWO_PI * math.floor((a + math.pi) / TWO_PI)


@numba.njit(cache=True)
def drive_profile(t, w_max, ramp):
    """Prescribed sprocket rotation (forward positive) at time ``t`` [s]: (angle, rate, accel).

    Rate: cubic step w(t) = w_max D^2 (3 - 2 D), D = t / ramp clipped to [0, 1] (the ADAMS STEP
    function; thesis §7.2: 270 deg/s reached at 1.0 s); the angle is its exact integral.
    """
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if ramp <= 0.0 or t >= ramp:
        return w_max * (0.5 * ramp + (t - ramp)), w_max, 0.0
    d = t / ramp
    return w_max * ramp * (d**3 - 0.5 * d**4), w_max * d * d * (3.0 - 2.0 * d), w_max * 6.0 * d * (1.0 - d) / ramp


@numba.njit(cache=True, inline="always")
def _face_contact(lx, lz, h, a, radius):
    """Circle centre at (lx, lz) in a shoe's frame vs the inner-face segment z = h, |x| <= a.

    Returns (penetration, x of the closest face point, unit normal (nx, nz) from that point
    towards the centre), penetration <= 0 meaning no contact.
    """
    if lz <= h:
        return -1.0, 0.0, 0.0, 1.0
    xc = lx
    if xc > a:
        xc = a
    elif xc < -a:
        xc = -a
    dx = lx - xc
    dz = lz - h
    dist = math.sqrt(dx * dx + dz * dz)
    if dist <= 0.0:
        return -1.0, 0.0, 0.0, 1.0
    return radius - dist, xc, dx / dist, dz / dist


@numba.njit(cache=True, inline="always")
def _tooth_contact(px, pz, sx, sz, phi_abs, teeth, r_t, r_tc, r_root, r_pin, which):
    """Pin centre (px, pz) vs one feature of the sprocket at (sx, sz) turned to ``phi_abs``:
    ``which`` = 0 the root disc, 1 and 2 the teeth before and after the pin's seat.

    Returns (penetration, nx, nz): the unit direction of the force on the pin (<= 0: no contact).
    """
    dx = px - sx
    dz = pz - sz
    rr = math.sqrt(dx * dx + dz * dz)
    if rr >= r_tc + r_t + r_pin or rr <= 0.0:
        return -1.0, 0.0, 1.0
    if which == 0:
        return r_root + r_pin - rr, dx / rr, dz / rr
    delta = TWO_PI / teeth
    u = (math.atan2(dz, dx) - phi_abs) / delta
    m = math.floor(u - 0.5) + (which - 1)  # teeth sit at (m + 1/2) tooth pitches from the seats
    ta = phi_abs + (m + 0.5) * delta
    ex = px - (sx + r_tc * math.cos(ta))
    ez = pz - (sz + r_tc * math.sin(ta))
    d = math.sqrt(ex * ex + ez * ez)
    if d <= 0.0:
        return -1.0, 0.0, 1.0
    return r_t + r_pin - d, ex / d, ez / d


@numba.njit(cache=True)
def _forces(prm, body, q, u, spin, circ, joint, gz, keys, rows, info, soilv, pshear, gtan,
            t, dt, step, settle, F, T, bl, bw, diag, cw, bins, bin_n, spos, svel, snorm, sarea, sout, advance):
    """Fill F (nb, 3) and T (spins) with all forces at (q, u, t); returns the soil grid arrays.

    ``advance``: the state moved by one step since the last evaluation, so the rigid-ground
    tangential springs accumulate v_t dt (False when re-evaluating an unchanged state, e.g. at
    the start of a kernel call; the soil's shear memory guards itself by the step index)."""
    nb = body.shape[0]
    ns = nb - SHOE0
    ngp = int(prm[P_NGP])
    g = prm[P_G]
    for d in range(ND):
        diag[d] = 0.0
    # -- gravity, settling damping ------------------------------------------------------------------
    alpha = prm[P_SETTLE] if settle else 0.0
    for b in range(nb):
        m = body[b, 0]
        F[b, 0] = -alpha * m * u[b, 0]
        F[b, 1] = -m * g - alpha * m * u[b, 1]
        F[b, 2] = -alpha * body[b, 1] * u[b, 2]
    for s in range(spin.shape[0]):
        T[s] = -alpha * spin[s, 0] * spin[s, 2]
    F[0, 0] -= prm[P_DRAWBAR]

    # -- drive ----------------------------------------------------------------------------------------
    if settle:
        ang, rate, acc = 0.0, 0.0, 0.0
    else:
        ang, rate, acc = drive_profile(t, prm[P_W_MAX], prm[P_RAMP])
    phi = prm[P_SPR_PHI0] - ang  # forward drive turns the sprocket clockwise
    phid = -rate
    phidd = -acc
    diag[D_PHID] = phid
    diag[D_PHIDD] = phidd
    F[0, 2] -= prm[P_SPR_I] * phidd

    # -- joints (compliant revolute) and torsion bars ---------------------------------------------------
    kj = prm[P_JK]
    cj = prm[P_JC]
    for jn in range(joint.shape[0]):
        a = int(joint[jn, J_A])
        b = int(joint[jn, J_B])
        ca, sa = math.cos(q[a, 2]), math.sin(q[a, 2])
        cb, sb = math.cos(q[b, 2]), math.sin(q[b, 2])
        rax = ca * joint[jn, J_AX] - sa * joint[jn, J_AZ]
        raz = sa * joint[jn, J_AX] + ca * joint[jn, J_AZ]
        rbx = cb * joint[jn, J_BX] - sb * joint[jn, J_BZ]
        rbz = sb * joint[jn, J_BX] + cb * joint[jn, J_BZ]
        dx = q[b, 0] + rbx - q[a, 0] - rax
        dz = q[b, 1] + rbz - q[a, 1] - raz
        dvx = u[b, 0] - u[b, 2] * rbz - u[a, 0] + u[a, 2] * raz
        dvz = u[b, 1] + u[b, 2] * rbx - u[a, 1] - u[a, 2] * rax
        fx = -(kj * dx + cj * dvx)
        fz = -(kj * dz + cj * dvz)
        if jn < 5:
            diag[D_JOINT + 2 * jn] = fx
            diag[D_JOINT + 2 * jn + 1] = fz
        F[b, 0] += fx
        F[b, 1] += fz
        F[b, 2] += rbx * fz - rbz * fx
        F[a, 0] -= fx
        F[a, 1] -= fz
        F[a, 2] -= rax * fz - raz * fx
        rel = q[b, 2] - q[a, 2] - joint[jn, J_FREE]
        tau = -(joint[jn, J_KR] * rel + joint[jn, J_CR] * (u[b, 2] - u[a, 2])) + joint[jn, J_TQ]
        F[b, 2] += tau
        F[a, 2] -= tau

    # -- tensioner --------------------------------------------------------------------------------------
    ch, sh = math.cos(q[0, 2]), math.sin(q[0, 2])
    tb = int(prm[P_T_BODY])
    ct_, st_ = math.cos(q[tb, 2]), math.sin(q[tb, 2])
    rhx = ch * prm[P_T_HX] - sh * prm[P_T_HZ]
    rhz = sh * prm[P_T_HX] + ch * prm[P_T_HZ]
    rbx = ct_ * prm[P_T_BX] - st_ * prm[P_T_BZ]
    rbz = st_ * prm[P_T_BX] + ct_ * prm[P_T_BZ]
    dx = q[tb, 0] + rbx - q[0, 0] - rhx
    dz = q[tb, 1] + rbz - q[0, 1] - rhz
    ln = math.sqrt(dx * dx + dz * dz)
    ex = dx / ln
    ez = dz / ln
    ldot = (u[tb, 0] - u[tb, 2] * rbz - u[0, 0] + u[0, 2] * rhz) * ex + (u[tb, 1] + u[tb, 2] * rbx - u[0, 1] - u[0, 2] * rhx) * ez
    ft = prm[P_T_PRE] + prm[P_T_K] * (prm[P_T_L0] - ln) - prm[P_T_C] * ldot
    diag[D_TENS] = ft
    F[tb, 0] += ft * ex
    F[tb, 1] += ft * ez
    F[tb, 2] += rbx * ft * ez - rbz * ft * ex
    F[0, 0] -= ft * ex
    F[0, 1] -= ft * ez
    F[0, 2] -= rhx * ft * ez - rhz * ft * ex

    # -- bushings (Eqs. 5.1-5.2) ---------------------------------------------------------------------------
    hp = 0.5 * prm[P_PITCH]
    kl, kn, cl, cn = prm[P_BK_L], prm[P_BK_N], prm[P_BC_L], prm[P_BC_N]
    kr, cr, th0 = prm[P_BK_R], prm[P_BC_R], prm[P_B_TH0]
    stretch = 0.0
    for i in range(ns):
        j = i + 1 if i + 1 < ns else 0
        bi = SHOE0 + i
        bj = SHOE0 + j
        ci, si = math.cos(q[bi, 2]), math.sin(q[bi, 2])
        cj_, sj_ = math.cos(q[bj, 2]), math.sin(q[bj, 2])
        # i_f = +hp along shoe i, j_f = -hp along shoe j
        rix = ci * hp
        riz = si * hp
        rjx = -cj_ * hp
        rjz = -sj_ * hp
        rx = q[bj, 0] + rjx - q[bi, 0] - rix
        rz = q[bj, 1] + rjz - q[bi, 1] - riz
        vx = u[bj, 0] - u[bj, 2] * rjz - u[bi, 0] + u[bi, 2] * riz
        vz = u[bj, 1] + u[bj, 2] * rjx - u[bi, 1] - u[bi, 2] * rix
        r_l = cj_ * rx + sj_ * rz
        r_n = -sj_ * rx + cj_ * rz
        v_l = cj_ * vx + sj_ * vz
        v_n = -sj_ * vx + cj_ * vz
        ql = -(kl * r_l + cl * v_l)
        qn = -(kn * r_n + cn * v_n)
        qx = cj_ * ql - sj_ * qn
        qz = sj_ * ql + cj_ * qn
        F[bj, 0] += qx
        F[bj, 1] += qz
        F[bj, 2] += rjx * qz - rjz * qx
        F[bi, 0] -= qx
        F[bi, 1] -= qz
        F[bi, 2] -= rix * qz - riz * qx
        dth = _wrap(q[bj, 2] - q[bi, 2] - th0)
        tau = -(kr * dth + cr * (u[bj, 2] - u[bi, 2]))
        F[bj, 2] += tau
        F[bi, 2] -= tau
        bl[i, 0] = ql
        bl[i, 1] = qn
        bw[i, 0] = qx
        bw[i, 1] = qz
        dd = math.sqrt(rx * rx + rz * rz)
        if dd > stretch:
            stretch = dd
    diag[D_STRETCH] = stretch

    # -- rolling elements: world centre, velocity ------------------------------------------------------
    nc = circ.shape[0]
    for c in range(nc):
        b = int(circ[c, C_BODY])
        cb, sb = math.cos(q[b, 2]), math.sin(q[b, 2])
        rx = cb * circ[c, C_LX] - sb * circ[c, C_LZ]
        rz = sb * circ[c, C_LX] + cb * circ[c, C_LZ]
        cw[c, 0] = q[b, 0] + rx
        cw[c, 1] = q[b, 1] + rz
        cw[c, 2] = u[b, 0] - u[b, 2] * rz
        cw[c, 3] = u[b, 1] + u[b, 2] * rx
    # sprocket centre (row nc)
    rsx = ch * prm[P_SPR_LX] - sh * prm[P_SPR_LZ]
    rsz = sh * prm[P_SPR_LX] + ch * prm[P_SPR_LZ]
    spx = q[0, 0] + rsx
    spz = q[0, 1] + rsz
    svx = u[0, 0] - u[0, 2] * rsz
    svz = u[0, 1] + u[0, 2] * rsx
    phi_abs = q[0, 2] + phi
    w_spr = u[0, 2] + phid
    r_a = prm[P_SPR_RA]
    r_pin = prm[P_PIN_R]
    teeth = prm[P_TEETH]
    r_t = prm[P_SPR_RT]
    r_tc = prm[P_SPR_RTC]
    r_root = prm[P_SPR_RROOT]

    # -- broad phase: bin the elements along the hull x axis ------------------------------------------------
    h_i = prm[P_FACE_H]
    a_face = prm[P_FACE_HALF]
    reach = math.sqrt(hp * hp + h_i * h_i) + r_pin + 0.02
    nbin = int(prm[P_NBIN])
    x0b = prm[P_BIN_X0]
    wbin = prm[P_BIN_W]
    for k in range(nbin):
        bin_n[k] = 0
    for c in range(nc + 1):
        if c < nc:
            xc = cw[c, 0] - q[0, 0]
            zc = cw[c, 1] - q[0, 1]
            rad = circ[c, C_R]
        else:
            xc = rsx
            zc = rsz
            rad = r_a
        xh = ch * xc + sh * zc
        lo = int(math.floor((xh - rad - reach - x0b) / wbin))
        hi = int(math.floor((xh + rad + reach - x0b) / wbin))
        if lo < 0:
            lo = 0
        if hi > nbin - 1:
            hi = nbin - 1
        for k in range(lo, hi + 1):
            if bin_n[k] < bins.shape[1]:
                bins[k, bin_n[k]] = c
                bin_n[k] += 1

    kw, ew, cmw, dmw, muw, vsw = prm[P_CW], prm[P_CW + 1], prm[P_CW + 2], prm[P_CW + 3], prm[P_CW + 4], prm[P_CW + 5]
    ks, es, cms, dms, mus, vss = prm[P_CS], prm[P_CS + 1], prm[P_CS + 2], prm[P_CS + 3], prm[P_CS + 4], prm[P_CS + 5]
    tooth_moment = 0.0

    # -- shoes: rolling-element, sprocket and ground contacts ---------------------------------------------------
    gmode = int(prm[P_GMODE])
    kg, eg, cmg, dmg, ktg, ctg = prm[P_CG], prm[P_CG + 1], prm[P_CG + 2], prm[P_CG + 3], prm[P_CG + 4], prm[P_CG + 5]
    mu_g = prm[P_MU]
    gd = prm[P_GD]
    ghalf = prm[P_GHALF]
    sel = int(prm[P_SEL])
    gx0 = prm[P_GX0]
    gdx = prm[P_GDX]
    ngz = gz.shape[0]
    gn_tot = 0.0
    gt_tot = 0.0
    gs_tot = 0.0
    for s in range(ns):
        b = SHOE0 + s
        xs = q[b, 0]
        zs = q[b, 1]
        cs, ss = math.cos(q[b, 2]), math.sin(q[b, 2])
        ws = u[b, 2]
        xh = ch * (xs - q[0, 0]) + sh * (zs - q[0, 1])
        kb = int(math.floor((xh - x0b) / wbin))
        if 0 <= kb < nbin:
            for it in range(bin_n[kb]):
                c = bins[kb, it]
                if c < nc:
                    # inner face vs wheel / idler / roller
                    wx = cw[c, 0] - xs
                    wz = cw[c, 1] - zs
                    lx = cs * wx + ss * wz
                    lz = -ss * wx + cs * wz
                    rad = circ[c, C_R]
                    pen, xcl, nlx, nlz = _face_contact(lx, lz, h_i, a_face, rad)
                    if pen <= 0.0:
                        continue
                    nx = cs * nlx - ss * nlz
                    nz = ss * nlx + cs * nlz
                    px = xs + cs * xcl - ss * h_i
                    pz = zs + ss * xcl + cs * h_i
                    vsx = u[b, 0] - ws * (pz - zs)
                    vsz = u[b, 1] + ws * (px - xs)
                    sp = int(circ[c, C_SPIN])
                    wsp = spin[sp, 2]
                    vcx = cw[c, 2] - wsp * (pz - cw[c, 1])
                    vcz = cw[c, 3] + wsp * (px - cw[c, 0])
                    rvx = vsx - vcx
                    rvz = vsz - vcz
                    fn = _penalty(pen, rvx * nx + rvz * nz, kw, ew, cmw, dmw)
                    vt = -rvx * nz + rvz * nx
                    ftan = -muw * fn * vt / math.sqrt(vt * vt + vsw * vsw)
                    fx = -fn * nx - ftan * nz
                    fz = -fn * nz + ftan * nx
                    F[b, 0] += fx
                    F[b, 1] += fz
                    F[b, 2] += (px - xs) * fz - (pz - zs) * fx
                    cbd = int(circ[c, C_BODY])
                    F[cbd, 0] -= fx
                    F[cbd, 1] -= fz
                    F[cbd, 2] -= (cw[c, 0] - q[cbd, 0]) * fz - (cw[c, 1] - q[cbd, 1]) * fx
                    T[sp] -= (px - cw[c, 0]) * fz - (pz - cw[c, 1]) * fx
                else:
                    # front pin vs sprocket teeth
                    pnx = xs + cs * hp
                    pnz = zs + ss * hp
                    for feat in range(3):
                        pen, nx, nz = _tooth_contact(pnx, pnz, spx, spz, phi_abs, teeth, r_t, r_tc, r_root, r_pin, feat)
                        if pen <= 0.0:
                            continue
                        px = pnx - r_pin * nx
                        pz = pnz - r_pin * nz
                        vpx = u[b, 0] - ws * (pz - zs)
                        vpz = u[b, 1] + ws * (px - xs)
                        vcx = svx - w_spr * (pz - spz)
                        vcz = svz + w_spr * (px - spx)
                        rvx = vpx - vcx
                        rvz = vpz - vcz
                        fn = _penalty(pen, -(rvx * nx + rvz * nz), ks, es, cms, dms)
                        vt = -rvx * nz + rvz * nx
                        ftan = -mus * fn * vt / math.sqrt(vt * vt + vss * vss)
                        fx = fn * nx - ftan * nz
                        fz = fn * nz + ftan * nx
                        F[b, 0] += fx
                        F[b, 1] += fz
                        F[b, 2] += (px - xs) * fz - (pz - zs) * fx
                        F[0, 0] -= fx
                        F[0, 1] -= fz
                        F[0, 2] -= (px - q[0, 0]) * fz - (pz - q[0, 1]) * fx
                        tooth_moment -= (px - spx) * fz - (pz - spz) * fx
        # ground face sample points
        if gmode == 0:
            continue
        if s == sel:
            cxg = xs + ss * gd
            czg = zs - cs * gd
            if gmode == 1:
                u_ = (cxg - gx0) / gdx
                iu = int(math.floor(u_))
                if iu < 0:
                    zg = gz[0]
                elif iu >= ngz - 1:
                    zg = gz[ngz - 1]
                else:
                    zg = gz[iu] + (u_ - iu) * (gz[iu + 1] - gz[iu])
            else:
                zg = info[INFO_Z0]
            sk = zg - czg
            diag[D_SINK] = sk if sk > 0.0 else 0.0
        for kk in range(ngp):
            lxp = -ghalf + (kk + 0.5) * (2.0 * ghalf / ngp)
            px = xs + cs * lxp + ss * gd
            pz = zs + ss * lxp - cs * gd
            vpx = u[b, 0] - ws * (pz - zs)
            vpz = u[b, 1] + ws * (px - xs)
            idx = s * ngp + kk
            if gmode == 2:
                spos[idx, 0] = px
                spos[idx, 1] = 0.0
                spos[idx, 2] = pz
                svel[idx, 0] = vpx
                svel[idx, 1] = 0.0
                svel[idx, 2] = vpz
                snorm[idx, 0] = -ss
                snorm[idx, 1] = 0.0
                snorm[idx, 2] = cs
                continue
            # rigid ground profile z_g(x), linear between samples
            u_ = (px - gx0) / gdx
            iu = int(math.floor(u_))
            if iu < 0:
                zg = gz[0]
                slope = 0.0
            elif iu >= ngz - 1:
                zg = gz[ngz - 1]
                slope = 0.0
            else:
                slope = (gz[iu + 1] - gz[iu]) / gdx
                zg = gz[iu] + (u_ - iu) * (gz[iu + 1] - gz[iu])
            inv = 1.0 / math.sqrt(1.0 + slope * slope)
            pen = (zg - pz) * inv
            if pen <= 0.0:
                gtan[idx] = 0.0
                continue
            gnx = -slope * inv
            gnz = inv
            fn = _penalty(pen, -(vpx * gnx + vpz * gnz), kg, eg, cmg, dmg)
            tx = gnz
            tz = -gnx
            vt = vpx * tx + vpz * tz
            ut = gtan[idx] + vt * dt if advance else gtan[idx]
            ftan = -ktg * ut - ctg * vt
            lim = mu_g * fn
            if ftan > lim:
                ftan = lim
                ut = -lim / ktg
            elif ftan < -lim:
                ftan = -lim
                ut = lim / ktg
            gtan[idx] = ut
            fx = fn * gnx + ftan * tx
            fz = fn * gnz + ftan * tz
            F[b, 0] += fx
            F[b, 1] += fz
            F[b, 2] += (px - xs) * fz - (pz - zs) * fx
            gn_tot += fz
            gt_tot += fx
            gs_tot += ftan * tx
            if s == sel:
                diag[D_SFN] += fz
                diag[D_SFT] += fx
    if gmode == 2:
        keys, rows = patch_forces(keys, rows, info, soilv, spos, svel, snorm, sarea, prm[P_WIDTH], dt, step,
                                  True, pshear, sout)
        for idx in range(ns * ngp):
            fx = sout[idx, OUT_FX]
            fz = sout[idx, OUT_FZ]
            if fx == 0.0 and fz == 0.0:
                continue
            s = idx // ngp
            b = SHOE0 + s
            F[b, 0] += fx
            F[b, 1] += fz
            F[b, 2] += (spos[idx, 0] - q[b, 0]) * fz - (spos[idx, 2] - q[b, 1]) * fx
            gn_tot += fz
            gt_tot += fx
            gs_tot += fx - sout[idx, OUT_P] * sarea[idx] * snorm[idx, 0]  # minus the pressure's part
            if s == sel:
                diag[D_SFN] += fz
                diag[D_SFT] += fx
    diag[D_GN] = gn_tot
    diag[D_GS] = gs_tot
    diag[D_GT] = gt_tot
    diag[D_TOOTH] = tooth_moment
    return keys, rows


@numba.njit(cache=True)
def _record(prm, body, q, u, F, bl, bw, diag, spans, out, k):
    """Write output sample ``k`` from the state and the forces evaluated at it."""
    nb = body.shape[0]
    ns = nb - SHOE0
    out[CH_VX, k] = u[0, 0]
    out[CH_X, k] = q[0, 0]
    out[CH_Z, k] = q[0, 1]
    out[CH_PITCH, k] = -q[0, 2]  # ISO 8855: positive nose down
    out[CH_VZ, k] = u[0, 1]
    out[CH_SPR_W, k] = -diag[D_PHID]
    # motor torque on the sprocket (counter-clockwise): I_s (theta_h'' + phi'') - pin moment
    th_dd = F[0, 2] / body[0, 1]
    tm = prm[P_SPR_I] * (th_dd + diag[D_PHIDD]) - diag[D_TOOTH]
    out[CH_SPR_T, k] = -tm  # forward drive positive
    out[CH_TENS, k] = diag[D_TENS]
    ch, sh = math.cos(q[0, 2]), math.sin(q[0, 2])
    hp = 0.5 * prm[P_PITCH]
    for sp in range(4):
        mx = q[0, 0] + ch * spans[sp, 0] - sh * spans[sp, 1]
        mz = q[0, 1] + sh * spans[sp, 0] + ch * spans[sp, 1]
        best = 1e300
        ib = 0
        for i in range(ns):
            b = SHOE0 + i
            px = q[b, 0] + math.cos(q[b, 2]) * hp - mx
            pz = q[b, 1] + math.sin(q[b, 2]) * hp - mz
            d2 = px * px + pz * pz
            if d2 < best:
                best = d2
                ib = i
        out[CH_SPAN + sp, k] = -bl[ib, 0]
    for a in range(5):
        out[CH_ARM + a, k] = prm[P_ARM_DESIGN] - (q[1 + a, 2] - q[0, 2])
    out[CH_IDLER, k] = (q[6, 2] - q[0, 2]) - prm[P_IDLER0]
    sel = int(prm[P_SEL])
    b = SHOE0 + sel
    cs, ss = math.cos(q[b, 2]), math.sin(q[b, 2])
    # lagging bushing of the selected shoe (forward drive: the shoe behind it in travel is sel + 1)
    qx = -bw[sel, 0]
    qz = -bw[sel, 1]
    out[CH_BFX, k] = cs * qx + ss * qz
    out[CH_BFZ, k] = -ss * qx + cs * qz
    out[CH_BF, k] = math.sqrt(qx * qx + qz * qz)
    out[CH_SINK, k] = diag[D_SINK]
    out[CH_SFN, k] = diag[D_SFN]
    out[CH_SFT, k] = diag[D_SFT]
    out[CH_GN, k] = diag[D_GN]
    out[CH_GT, k] = diag[D_GT]
    out[CH_GS, k] = diag[D_GS]
    for a in range(5):
        # the arm's force on the hull at the pivot (reaction of diag's hull-on-arm force), hull axes
        fxw = -diag[D_JOINT + 2 * a]
        fzw = -diag[D_JOINT + 2 * a + 1]
        out[CH_JOINT + 2 * a, k] = ch * fxw + sh * fzw
        out[CH_JOINT + 2 * a + 1, k] = -sh * fxw + ch * fzw


@numba.njit(cache=True)
def run_tracked(prm, body, q, u, spin, circ, joint, spans, gz, keys, rows, info, soilv, pshear, gtan,
                t0, step0, n_out, substeps, dt, settle, out):
    """Integrate ``(n_out - 1) * substeps`` steps of ``dt`` from time ``t0``; record ``out[:, k]``
    every ``substeps`` steps (k = 0 is the initial state). State arrays are updated in place.

    ``settle``: the drive is locked at its t = 0 angle and a mass-proportional damping
    ``-alpha m v`` (alpha = prm[P_SETTLE]) brings the model to rest (static equilibrium).
    Returns ``(status, steps_done, keys, rows)`` (the soil grid may have been reallocated).
    """
    nb = body.shape[0]
    ns = nb - SHOE0
    ngp = int(prm[P_NGP])
    nsp = spin.shape[0]
    F = np.zeros((nb, 3))
    T = np.zeros(nsp)
    bl = np.zeros((ns, 2))
    bw = np.zeros((ns, 2))
    diag = np.zeros(ND)
    cw = np.zeros((circ.shape[0], 4))
    nbin = int(prm[P_NBIN])
    bins = np.zeros((nbin, circ.shape[0] + 1), dtype=np.int64)
    bin_n = np.zeros(nbin, dtype=np.int64)
    npt = ns * ngp
    spos = np.zeros((npt, 3))
    svel = np.zeros((npt, 3))
    snorm = np.zeros((npt, 3))
    sarea = np.full(npt, 2.0 * prm[P_GHALF] / ngp * prm[P_WIDTH])
    sout = np.zeros((npt, NOUT))
    t = t0
    step = step0
    keys, rows = _forces(prm, body, q, u, spin, circ, joint, gz, keys, rows, info, soilv, pshear, gtan,
                         t, dt, step, settle, F, T, bl, bw, diag, cw, bins, bin_n, spos, svel, snorm, sarea, sout,
                         False)
    _record(prm, body, q, u, F, bl, bw, diag, spans, out, 0)
    inv_m = np.empty(nb)
    inv_i = np.empty(nb)
    for b in range(nb):
        inv_m[b] = 1.0 / body[b, 0]
        inv_i[b] = 1.0 / body[b, 1]
    brk = prm[P_BREAK]
    for k in range(1, n_out):
        for _sub in range(substeps):
            for b in range(nb):
                u[b, 0] += dt * F[b, 0] * inv_m[b]
                u[b, 1] += dt * F[b, 1] * inv_m[b]
                u[b, 2] += dt * F[b, 2] * inv_i[b]
                q[b, 0] += dt * u[b, 0]
                q[b, 1] += dt * u[b, 1]
                q[b, 2] += dt * u[b, 2]
            for s in range(nsp):
                spin[s, 2] += dt * T[s] / spin[s, 0]
                spin[s, 1] += dt * spin[s, 2]
            t = t0 + (step - step0 + 1) * dt
            step += 1
            keys, rows = _forces(prm, body, q, u, spin, circ, joint, gz, keys, rows, info, soilv, pshear, gtan,
                                 t, dt, step, settle, F, T, bl, bw, diag, cw, bins, bin_n, spos, svel, snorm,
                                 sarea, sout, True)
        _record(prm, body, q, u, F, bl, bw, diag, spans, out, k)
        for b in range(nb):
            if not (math.isfinite(q[b, 0]) and math.isfinite(q[b, 1]) and math.isfinite(u[b, 0])
                    and math.isfinite(u[b, 1]) and math.isfinite(u[b, 2])):
                return STATUS_NONFINITE, step - step0, keys, rows
        if diag[D_STRETCH] > brk:
            return STATUS_CHAIN_BROKEN, step - step0, keys, rows
        if abs(q[0, 2]) > 1.2:
            return STATUS_ROLLOVER, step - step0, keys, rows
    return STATUS_OK, step - step0, keys, rows


@numba.njit(cache=True)
def mechanical_energy(prm, body, q, u, spin, circ, joint):
    """Total mechanical energy [J] of the model without ground: kinetic (bodies, spins, the
    sprocket inside the hull's inertia) + gravity + bushings + joints + torsion bars + tensioner
    + penalty contacts (wheel faces, sprocket teeth: K d^(e+1) / (e+1)). The sprocket must be
    locked to the hull (the energy of a prescribed motion is not conserved)."""
    nb = body.shape[0]
    ns = nb - SHOE0
    g = prm[P_G]
    e = 0.0
    for b in range(nb):
        e += 0.5 * body[b, 0] * (u[b, 0] ** 2 + u[b, 1] ** 2) + 0.5 * body[b, 1] * u[b, 2] ** 2 + body[b, 0] * g * q[b, 1]
    for s in range(spin.shape[0]):
        e += 0.5 * spin[s, 0] * spin[s, 2] ** 2
    kj = prm[P_JK]
    for jn in range(joint.shape[0]):
        a = int(joint[jn, J_A])
        b = int(joint[jn, J_B])
        ca, sa = math.cos(q[a, 2]), math.sin(q[a, 2])
        cb, sb = math.cos(q[b, 2]), math.sin(q[b, 2])
        dx = q[b, 0] + cb * joint[jn, J_BX] - sb * joint[jn, J_BZ] - q[a, 0] - ca * joint[jn, J_AX] + sa * joint[jn, J_AZ]
        dz = q[b, 1] + sb * joint[jn, J_BX] + cb * joint[jn, J_BZ] - q[a, 1] - sa * joint[jn, J_AX] - ca * joint[jn, J_AZ]
        e += 0.5 * kj * (dx * dx + dz * dz)
        rel = q[b, 2] - q[a, 2] - joint[jn, J_FREE]
        e += 0.5 * joint[jn, J_KR] * rel * rel - joint[jn, J_TQ] * rel
    ch, sh = math.cos(q[0, 2]), math.sin(q[0, 2])
    tb = int(prm[P_T_BODY])
    ct_, st_ = math.cos(q[tb, 2]), math.sin(q[tb, 2])
    dx = q[tb, 0] + ct_ * prm[P_T_BX] - st_ * prm[P_T_BZ] - q[0, 0] - ch * prm[P_T_HX] + sh * prm[P_T_HZ]
    dz = q[tb, 1] + st_ * prm[P_T_BX] + ct_ * prm[P_T_BZ] - q[0, 1] - sh * prm[P_T_HX] - ch * prm[P_T_HZ]
    dl = prm[P_T_L0] - math.sqrt(dx * dx + dz * dz)
    e += prm[P_T_PRE] * dl + 0.5 * prm[P_T_K] * dl * dl
    hp = 0.5 * prm[P_PITCH]
    for i in range(ns):
        j = i + 1 if i + 1 < ns else 0
        bi = SHOE0 + i
        bj = SHOE0 + j
        cj_, sj_ = math.cos(q[bj, 2]), math.sin(q[bj, 2])
        rx = q[bj, 0] - cj_ * hp - q[bi, 0] - math.cos(q[bi, 2]) * hp
        rz = q[bj, 1] - sj_ * hp - q[bi, 1] - math.sin(q[bi, 2]) * hp
        r_l = cj_ * rx + sj_ * rz
        r_n = -sj_ * rx + cj_ * rz
        dth = _wrap(q[bj, 2] - q[bi, 2] - prm[P_B_TH0])
        e += 0.5 * (prm[P_BK_L] * r_l * r_l + prm[P_BK_N] * r_n * r_n + prm[P_BK_R] * dth * dth)
    kw, ew = prm[P_CW], prm[P_CW + 1]
    ks, es = prm[P_CS], prm[P_CS + 1]
    h_i = prm[P_FACE_H]
    a_face = prm[P_FACE_HALF]
    sx = q[0, 0] + ch * prm[P_SPR_LX] - sh * prm[P_SPR_LZ]
    sz = q[0, 1] + sh * prm[P_SPR_LX] + ch * prm[P_SPR_LZ]
    phi_abs = q[0, 2] + prm[P_SPR_PHI0]
    for s in range(ns):
        b = SHOE0 + s
        cs, ss = math.cos(q[b, 2]), math.sin(q[b, 2])
        for c in range(circ.shape[0]):
            cb_ = int(circ[c, C_BODY])
            cc, sc = math.cos(q[cb_, 2]), math.sin(q[cb_, 2])
            wx = q[cb_, 0] + cc * circ[c, C_LX] - sc * circ[c, C_LZ] - q[b, 0]
            wz = q[cb_, 1] + sc * circ[c, C_LX] + cc * circ[c, C_LZ] - q[b, 1]
            pen, _x, _nx, _nz = _face_contact(cs * wx + ss * wz, -ss * wx + cs * wz, h_i, a_face, circ[c, C_R])
            if pen > 0.0:
                e += kw * pen ** (ew + 1.0) / (ew + 1.0)
        for feat in range(3):
            pen, _nx, _nz = _tooth_contact(q[b, 0] + cs * hp, q[b, 1] + ss * hp, sx, sz, phi_abs, prm[P_TEETH],
                                           prm[P_SPR_RT], prm[P_SPR_RTC], prm[P_SPR_RROOT], prm[P_PIN_R], feat)
            if pen > 0.0:
                e += ks * pen ** (es + 1.0) / (es + 1.0)
    return e
