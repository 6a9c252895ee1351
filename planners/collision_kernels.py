"""Eq. (5-7)'s compiled kernels for the collision rows of two arms' key points (contributors.CollisionLimit,
the shield's fast path, planners/projection.py): each pair's geometry, the certified pre-screen (1) of the
pairs whose row a box of velocities might violate (``_collision_candidates``; ``_screen_by_reach``, the
same candidates mostly without a square root), and the rows that survive the exact screen (2)
(``_collision_rows``). Kept apart from the contributors so that every caller reads one copy.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dualarm_env.world import _keep_row
from dualarm_env.world import _speed_bounds as _point_speed_bounds


@njit(cache=True)
def _pair_geometry(u0, u1, u2, keep, K, squared):
    """Distance, unit (or 2x for squared) direction, rhs K D_dis and the bound's gain for one pair that
    must keep ``keep`` (D for two of the paper's key points)."""
    d = np.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    if squared:
        return d, 2.0 * u0, 2.0 * u1, 2.0 * u2, K * (d * d - keep * keep), 2.0 * d
    dd = max(d, 1e-12)
    return d, u0 / dd, u1 / dd, u2 / dd, K * (d - keep), 1.0


@njit(cache=True)
def _collision_candidates(p1, o1, f1, p2, o2, f2, lb, ub, clearance, rho1, rho2, K, squared, screen, dist, vmax, s1, s2,
                          candidates):
    """Eq. (6) distances of every key-point pair (k, l), which must keep clearance + rho1[k] + rho2[l]
    (rho = 0 and clearance D for the paper's key points), and the certified pre-screen (1): with
    ``screen``, a pair is a candidate only if the speed bound of its two points can close its margin,
    gain * (s_1k + s_2l) > K D_dis. No Jacobian is needed. Returns the number of candidates."""
    a, nb, n1 = p1.shape[0], p2.shape[0], o1.shape[0]
    for j in range(vmax.shape[0]):
        vmax[j] = max(abs(lb[j]), abs(ub[j]))
    if screen:
        _point_speed_bounds(p1, o1, f1, vmax[:n1], s1)
        _point_speed_bounds(p2, o2, f2, vmax[n1:], s2)
    count = 0
    for k in range(a):
        for l in range(nb):
            d, _, _, _, rhs, gain = _pair_geometry(p1[k, 0] - p2[l, 0], p1[k, 1] - p2[l, 1], p1[k, 2] - p2[l, 2],
                                                   clearance + rho1[k] + rho2[l], K, squared)
            dist[k, l] = d
            if not screen or gain * (s1[k] + s2[l]) > rhs:
                candidates[count] = k * nb + l
                count += 1
    return count


def joint_point_lengths(chain, points: slice = slice(1, None)) -> np.ndarray:
    """(points, joints) upper bounds on ||p_k - o_j|| over every configuration of an ``ArmChain``: the chain's
    constant segment lengths from joint j's origin to point k's link, plus point k's offset in that link
    (0 for joints that do not move point k)."""
    segments = np.linalg.norm(chain._fixed_p, axis=1)  # |o_{i+1} - o_i| = |fixed_p[i + 1]|, whatever q
    frames, offsets = chain._point_frames[points], np.linalg.norm(chain._point_local[points], axis=1)
    out = np.zeros((len(frames), chain.n))
    for k, f in enumerate(frames):
        for j in range(f):
            out[k, j] = segments[j + 1:f].sum() + offsets[k]
    return out


@njit(cache=True)
def _screen_by_reach(p1, o1, f1, p2, o2, f2, lb, ub, clearance, rho1, rho2, K, vmax, s1, s2, candidates, lengths1,
                     lengths2):
    """The screen of ``_collision_candidates`` (distance metric) without a square root for most pairs (the
    batched shield's): with ``lengths`` (``joint_point_lengths``), u_k = sum_j lengths[k, j] vmax_j >= s_k
    bounds each point's speed without a root, so a pair with d^2 > (keep + (u_1k + u_2l) / K + 1e-9)^2 cannot
    be a candidate (its K D_dis exceeds s_1k + s_2l by K 1e-9, far beyond rounding); the pairs left get their
    points' exact bounds (as ``_point_speed_bounds`` computes them, once per point) and are decided on d^2
    against (T -+ 1e-9)^2, T = keep + (s_1k + s_2l) / K, or inside that band by the full screen's own
    arithmetic; a point of arm 1 whose distance to the box around arm 2's points exceeds its largest such
    threshold skips its pairs. The candidates are those of the full screen."""
    a, nb, n1 = p1.shape[0], p2.shape[0], o1.shape[0]
    for j in range(vmax.shape[0]):
        vmax[j] = max(abs(lb[j]), abs(ub[j]))
    u1, u2 = np.zeros(a), np.zeros(nb)
    for k in range(a):
        for j in range(n1):
            u1[k] += lengths1[k, j] * vmax[j]
    for l in range(nb):
        for j in range(vmax.shape[0] - n1):
            u2[l] += lengths2[l, j] * vmax[n1 + j]
    s1[:] = -1.0  # exact bounds not computed yet
    s2[:] = -1.0
    inverse = 1.0 / K
    box_lo, box_hi = np.full(3, np.inf), np.full(3, -np.inf)  # arm 2's points' box, its largest radius and bound
    rho2_max, u2_max = 0.0, 0.0
    for l in range(nb):
        for c in range(3):
            box_lo[c] = min(box_lo[c], p2[l, c])
            box_hi[c] = max(box_hi[c], p2[l, c])
        rho2_max, u2_max = max(rho2_max, rho2[l]), max(u2_max, u2[l])
    count = 0
    for k in range(a):
        gap = 0.0  # from point k to the box, <= its distance to every point of arm 2
        for c in range(3):
            g = max(box_lo[c] - p1[k, c], 0.0, p1[k, c] - box_hi[c])
            gap += g * g
        far = clearance + rho1[k] + rho2_max + (u1[k] + u2_max) * inverse + 1e-9
        if gap > far * far:
            continue  # no pair of point k can be a candidate
        for l in range(nb):
            u0, v0, w0 = p1[k, 0] - p2[l, 0], p1[k, 1] - p2[l, 1], p1[k, 2] - p2[l, 2]
            squared = u0 * u0 + v0 * v0 + w0 * w0
            keep = clearance + rho1[k] + rho2[l]
            far = keep + (u1[k] + u2[l]) * inverse + 1e-9
            if squared > far * far:
                continue
            if s1[k] < 0.0:
                _point_speed_bounds(p1[k:k + 1], o1, f1[k:k + 1], vmax[:n1], s1[k:k + 1])
            if s2[l] < 0.0:
                _point_speed_bounds(p2[l:l + 1], o2, f2[l:l + 1], vmax[n1:], s2[l:l + 1])
            threshold = keep + (s1[k] + s2[l]) * inverse
            far, near = threshold + 1e-9, threshold - 1e-9
            if squared > far * far:
                continue
            if near <= 0.0 or squared >= near * near:  # within the band: the full screen decides
                _, _, _, _, rhs, gain = _pair_geometry(u0, v0, w0, keep, K, False)
                if not gain * (s1[k] + s2[l]) > rhs:
                    continue
            candidates[count] = k * nb + l
            count += 1
    return count


@njit(cache=True)
def _collision_rows(p1, J1, p2, J2, candidates, n_candidates, lb, ub, clearance, rho1, rho2, K, squared, screen, G, h, scale,
                    ids, start, id_offset):
    """Eq. (5-7) for the candidate pairs: row [-u^T J_1k, u^T J_2l] <= K D_dis, kept (2) unless no
    velocity in the box [lb, ub] can violate it, max_box G_kl qdot = sum_j max(G_kl,j lb_j, G_kl,j ub_j)
    <= K D_dis (with ``screen``; exact: such a row cannot bind). (1) bounds that maximum by
    sum_j |G_kl,j| max(|lb_j|, |ub_j|), so the pre-screen drops only rows (2) would drop; in dynamic mode
    the box is the motors' one-step reach, much narrower than the symmetric bound. Rows are written
    unit-norm from ``start`` on, with ids id_offset + k * b + l; returns how many were kept."""
    nb, n1 = p2.shape[0], J1.shape[2]
    n = G.shape[1]
    count = start
    for c in range(n_candidates):
        k, l = candidates[c] // nb, candidates[c] % nb
        _, u0, u1, u2, rhs, _ = _pair_geometry(p1[k, 0] - p2[l, 0], p1[k, 1] - p2[l, 1], p1[k, 2] - p2[l, 2],
                                               clearance + rho1[k] + rho2[l], K, squared)
        reach, norm = 0.0, 0.0
        for j in range(n1):
            g = -(u0 * J1[k, 0, j] + u1 * J1[k, 1, j] + u2 * J1[k, 2, j])
            G[count, j] = g
            reach += max(g * lb[j], g * ub[j])
            norm += g * g
        for j in range(n - n1):
            g = u0 * J2[l, 0, j] + u1 * J2[l, 1, j] + u2 * J2[l, 2, j]
            G[count, n1 + j] = g
            reach += max(g * lb[n1 + j], g * ub[n1 + j])
            norm += g * g
        count = _keep_row(G, h, scale, ids, count, rhs, reach, norm, screen, id_offset + candidates[c])
    return count - start


