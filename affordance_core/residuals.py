"""Distances of points to tapered superquadrics in the fitter's parameter vector, with their Jacobians.

Theta (S, 13) per hypothesis: log a1..a3, e1, e2, kx, ky, a rotation increment w (3) and the centre t (3),
with the rotation kept apart as matrices (S, 3, 3); points in the fitter's normalised units. The radial
distance, its first-order Euclidean factor and their analytic Jacobians (``_residuals``), the
closest-point distance (``_euclidean``) and the canonical-frame helpers they share."""

from __future__ import annotations

import numpy as np

_OBLIQUITY = (0.2, 10.0)  # bounds on the radial-to-Euclidean distance factor
_TINY = 1e-9  # floor for coordinates and radii in normalised units
_CLOSEST_STEP_SIZES = (1.0, 0.5)  # fractions of the tangent-plane step tried
_AXIS_PASSES = 2  # Newton passes for the surface point straight along a tapered part's z axis
_CLOSEST_STEPS = 1  # tangent-plane steps per closest-point call (each LM iteration goes on from the last)
# Parameter vector: log a1..a3, e1, e2, kx, ky, rotation increment w (3), translation t (3).
_N_PARAMS = 13


def _distances(theta: np.ndarray, rot: np.ndarray, x: np.ndarray) -> np.ndarray:
    """First-order Euclidean distances (S, N) of points x (N, 3) to S superquadrics."""
    d, factor, _, _ = _residuals(theta, rot, x, jac=False)
    return d * factor


def _rotvec_to_matrix(w: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vectors (S, 3) to matrices (S, 3, 3)."""
    angle = np.linalg.norm(w, axis=1)
    k = w / np.where(angle > 0, angle, 1.0)[:, None]
    cross = np.zeros((len(w), 3, 3))
    cross[:, 0, 1], cross[:, 0, 2], cross[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    cross = cross - cross.transpose(0, 2, 1)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3)[None] + s * cross + (1.0 - c) * (cross @ cross)


def _canonical(theta: np.ndarray, rot: np.ndarray, x: np.ndarray):
    """Part-frame points q (S, N, 3) of points x (N, 3) or (S, N, 3), z/a3, the raw taper
    factors and the untapered coordinates."""
    q = ((x[None] if x.ndim == 2 else x) - theta[:, None, 10:13]) @ rot
    tz = q[..., 2] / np.exp(theta[:, 2:3])
    fx_raw, fy_raw = theta[:, 5:6] * tz + 1.0, theta[:, 6:7] * tz + 1.0
    canonical = (q[..., 0] / np.maximum(fx_raw, 1e-6), q[..., 1] / np.maximum(fy_raw, 1e-6), q[..., 2])
    return q, tz, fx_raw, fy_raw, canonical


def _log_terms(theta: np.ndarray, cx: np.ndarray, cy: np.ndarray, cz: np.ndarray):
    """At canonical coordinates (S, N) each: |c| + tiny per axis, the exponent-scaled logs
    lx, ly, lz of |c|/a, log u = log(e^lx + e^ly), A = (e2/e1) log u and log F = log(e^A + e^lz)."""
    e1, e2 = theta[:, 3:4], theta[:, 4:5]
    ax, ay, az = np.abs(cx) + _TINY, np.abs(cy) + _TINY, np.abs(cz) + _TINY
    lx = (2.0 / e2) * (np.log(ax) - theta[:, 0:1])
    ly = (2.0 / e2) * (np.log(ay) - theta[:, 1:2])
    lz = (2.0 / e1) * (np.log(az) - theta[:, 2:3])
    log_u = np.logaddexp(lx, ly)
    big_a = (e2 / e1) * log_u
    return (ax, ay, az), (lx, ly, lz), log_u, big_a, np.logaddexp(big_a, lz)


def _log_f(theta: np.ndarray, c: np.ndarray) -> np.ndarray:
    """log F (S, N) at canonical points c (S, N, 3)."""
    return _log_terms(theta, c[..., 0], c[..., 1], c[..., 2])[4]


def _onto_surface(theta: np.ndarray, c: np.ndarray, log_f: np.ndarray | None = None) -> np.ndarray:
    """Canonical points c (S, N, 3) scaled onto the surface along their canonical rays from the
    centre (a point at the centre goes to the end of the z axis)."""
    at_centre = np.sum(c * c, axis=-1) < _TINY
    c = np.where(at_centre[..., None], np.array([0.0, 0.0, 1.0]), c)
    if log_f is None or at_centre.any():
        log_f = _log_f(theta, c)
    return c * np.exp(-0.5 * theta[:, 3:4] * log_f)[..., None]


def _along_axes(theta: np.ndarray, q: np.ndarray, c: np.ndarray) -> list[np.ndarray]:
    """The surface points (S, N, 3, canonical) reached from part-frame points q (S, N, 3), of
    canonical coordinates c, along each part axis (NaN where that line misses the surface).

    A point inside a thin part near its mid-plane sees the rim along its ray, where the
    tangent-plane steps cannot move; the nearest face is straight along the thin axis.
    Along x or y the taper factor stays put; along z it changes with z, so z is found by
    Newton's method on log F from the untapered answer, and put back on the surface along
    its ray.
    """
    e1, e2 = theta[:, 3:4], theta[:, 4:5]
    a = np.exp(theta[:, None, 0:3])
    exponent = np.stack([2.0 / e2, 2.0 / e2, 2.0 / e1], axis=-1)
    feet = []
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        power = (np.abs(c) / a) ** exponent
        room = np.maximum(1.0 - power[..., 2], 0.0) ** (e1 / e2)  # the xy term's share left by z
        for axis in (0, 1):
            end = a[..., axis] * (room - power[..., 1 - axis]) ** (0.5 * e2)
            foot = c.copy()
            foot[..., axis] = np.where(c[..., axis] < 0.0, -end, end)
            feet.append(foot)

        def on_z_line(z: np.ndarray) -> np.ndarray:  # the canonical point of q's z line at part-frame z
            t = z / a[..., 2]
            return np.stack([q[..., 0] / np.maximum(theta[:, 5:6] * t + 1.0, 1e-6),
                             q[..., 1] / np.maximum(theta[:, 6:7] * t + 1.0, 1e-6), z], axis=-1)

        u = power[..., 0] + power[..., 1]
        z = np.where(c[..., 2] < 0.0, -1.0, 1.0) * a[..., 2] * (1.0 - u ** (e2 / e1)) ** (0.5 * e1)
        missed = np.isnan(z)
        z = np.nan_to_num(z)
        for _ in range(_AXIS_PASSES):  # Newton on log F along the part's z line through q
            foot = on_z_line(z)
            slope = (2.0 / e1) * _log_f_gradient(theta, foot)[..., 2]
            step = _log_f(theta, foot) / np.where(np.abs(slope) > _TINY, slope, np.inf)
            z = np.clip(z - step, -a[..., 2], a[..., 2])
    feet.append(np.where(missed[..., None], np.nan, _onto_surface(theta, on_z_line(z))))
    return feet


def _deformed(theta: np.ndarray, rot: np.ndarray, c: np.ndarray) -> np.ndarray:
    """World points (S, N, 3) of canonical points c (S, N, 3): tapered, rotated and placed."""
    t = c[..., 2] / np.exp(theta[:, 2:3])
    part = np.stack([c[..., 0] * (theta[:, 5:6] * t + 1.0), c[..., 1] * (theta[:, 6:7] * t + 1.0), c[..., 2]], axis=-1)
    return part @ np.swapaxes(rot, 1, 2) + theta[:, None, 10:13]


def _log_f_gradient(theta: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Gradient (S, N, 3) of (e1/2) log F in the (tapered) part frame at canonical points c (S, N, 3);
    the chain through the taper is that of :func:`_residuals`."""
    kx, ky = theta[:, 5:6], theta[:, 6:7]
    a3 = np.exp(theta[:, 2:3])
    (ax, ay, az), (lx, _, _), log_u, big_a, log_f = _log_terms(theta, c[..., 0], c[..., 1], c[..., 2])
    w_a = np.exp(big_a - log_f)
    w_x = np.exp(lx - log_u)
    sign = np.sign(c)
    gfx, gfy, gfz = w_a * w_x * sign[..., 0] / ax, w_a * (1.0 - w_x) * sign[..., 1] / ay, (1.0 - w_a) * sign[..., 2] / az
    fx, fy = np.maximum(kx * c[..., 2] / a3 + 1.0, 1e-6), np.maximum(ky * c[..., 2] / a3 + 1.0, 1e-6)
    taper_z = gfx * (c[..., 0] / fx) * kx + gfy * (c[..., 1] / fy) * ky
    return np.stack([gfx / fx, gfy / fy, gfz - taper_z / a3], axis=-1)


def _surface_normals(theta: np.ndarray, rot: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Unit outward world normals (S, N, 3) at the surface points of canonical coordinates c (S, N, 3)."""
    g = _log_f_gradient(theta, c) @ np.swapaxes(rot, 1, 2)
    return g / np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), _TINY)


def _euclidean(theta: np.ndarray, rot: np.ndarray, x: np.ndarray, start: np.ndarray | None = None):
    """Signed Euclidean distances (S, N) of points x (N, 3) to S superquadrics (> 0 outside),
    in the units of x, their Jacobian (S, N, 13), the reach (as :func:`_residuals`) and the
    canonical closest points (S, N, 3), the start of the next call.

    The closest point starts as the nearest of: the surface point on the canonical ray
    from the centre through x, ``start`` (the last call's closest points, canonical, so
    they move with the part) put back on the surface along its ray, and, on a cold call,
    the surface points straight along each canonical axis from x. Then each step moves it
    towards the foot of x on its tangent plane, puts it back on the surface along its
    ray, and keeps it only if it is nearer (_CLOSEST_STEPS a call). So the distance is
    that to a surface point: it never understates the exact one, which the first-order
    distance does near edges (and fits then exploit it). At the closest point p the
    distance's derivative is that of the radial distance d at p, held fixed in the world,
    over |grad d| (envelope theorem), here unclipped.
    """
    q, _, _, _, canonical = _canonical(theta, rot, x)
    canonical = np.stack(canonical, axis=-1)
    log_f = _log_f(theta, canonical)
    candidates = [_onto_surface(theta, canonical, log_f)]
    candidates += _along_axes(theta, q, canonical) if start is None else [_onto_surface(theta, start)]
    c, p, dist = _nearest_of(theta, rot, x, candidates)
    for _ in range(_CLOSEST_STEPS):
        normal = _surface_normals(theta, rot, c)
        step = (x[None] - p) - np.sum((x[None] - p) * normal, axis=-1, keepdims=True) * normal
        steps = [_onto_surface(theta, np.stack(_canonical(theta, rot, p + size * step)[4], axis=-1))
                 for size in _CLOSEST_STEP_SIZES]
        c, p, dist = _nearest_of(theta, rot, x, steps, (c, p, dist))
    _, inv_norm, jac, _ = _residuals(theta, rot, p, clip_factor=False)
    return np.where(log_f < 0.0, -dist, dist), jac * inv_norm[..., None], np.abs(canonical) + _TINY, c


def _nearest_of(theta, rot, x, candidates, best=None):
    """Of canonical surface points (each (S, N, 3), NaN where missing), and of ``best`` (c, p, dist)
    if given, the nearest to x per point: canonical points, world points and distances."""
    for cand in candidates:
        p_new = _deformed(theta, rot, cand)
        dist_new = _norm(x[None] - p_new)
        if best is None:
            best = cand, p_new, dist_new
            continue
        closer = dist_new < best[2]  # False where the candidate is NaN
        best = (np.where(closer[..., None], cand, best[0]), np.where(closer[..., None], p_new, best[1]),
                np.where(closer, dist_new, best[2]))
    return best


def _norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norms along the last axis (S, N, 3) -> (S, N)."""
    return np.sqrt(np.einsum("snk,snk->sn", v, v))


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross products along the last axis (np.cross is several times slower on small batches)."""
    return np.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
                     u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                     u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)


def _residuals(theta: np.ndarray, rot: np.ndarray, x: np.ndarray, jac: bool = True, exact: bool = False,
               clip_factor: bool = True):
    """Radial distances d (S, N) of points x (N, 3) to S superquadrics, the factors (S, N)
    turning them into first-order Euclidean distances, and the Jacobian (S, N, 13) of d,
    or with exact of factor * d. clip_factor: the factor is bounded as _OBLIQUITY says
    (otherwise only kept finite: on the surface it is exactly 1/|grad d|).

    The Jacobian's rotation columns are for a small rotation ``rot @ exp([w]x)``.
    """
    a = np.exp(theta[:, 0:3])[:, None, :]
    e1 = theta[:, 3:4]
    kx, ky = theta[:, 5:6], theta[:, 6:7]
    a3 = a[..., 2]
    q, tz, fx_raw, fy_raw, (cx, cy, cz) = _canonical(theta, rot, x)
    fx, fy = np.maximum(fx_raw, 1e-6), np.maximum(fy_raw, 1e-6)
    (ax, ay, az), (lx, ly, lz), log_u, big_a, log_f = _log_terms(theta, cx, cy, cz)
    rho = np.sqrt(cx**2 + cy**2 + cz**2 + _TINY**2)
    h = rho * np.exp(-0.5 * e1 * log_f)  # distance from the centre to the surface along the ray
    d = rho - h
    w_a = np.exp(big_a - log_f)
    w_b = 1.0 - w_a
    w_x = np.exp(lx - log_u)
    w_y = 1.0 - w_x
    radial = (1.0 - h / rho) / rho
    sx, sy, sz = np.sign(cx), np.sign(cy), np.sign(cz)
    # (e1/2) grad log F in the canonical frame; times rho it is 1/cos of the ray-normal angle.
    gfx, gfy, gfz = w_a * w_x * sx / ax, w_a * w_y * sy / ay, w_b * sz / az
    live_x, live_y = fx_raw > 1e-6, fy_raw > 1e-6
    dfx, dfy = np.where(live_x, cx / fx, 0.0), np.where(live_y, cy / fy, 0.0)  # -dX/dfx, -dY/dfy
    d_cx, d_cy, d_cz = radial * cx + h * gfx, radial * cy + h * gfy, radial * cz + h * gfz
    taper_z = d_cx * dfx * kx + d_cy * dfy * ky
    g = np.stack([d_cx / fx, d_cy / fy, d_cz - taper_z / a3], axis=-1)  # gradient of d in the part frame
    # The radial distance overstates the Euclidean one by 1/cos of the ray-normal
    # angle, which lets partial views pull the centre off. Divide by that factor,
    # |grad d| on the surface, computed from the level set through the point (so
    # it is constant along each ray); see _factor_jacobian for its derivative.
    tz_f = gfx * dfx * kx + gfy * dfy * ky
    obliquity = rho * np.sqrt((gfx / fx) ** 2 + (gfy / fy) ** 2 + (gfz - tz_f / a3) ** 2)
    inv_norm = 1.0 / (np.clip(obliquity, *_OBLIQUITY) if clip_factor else np.maximum(obliquity, _TINY))
    reach = np.stack([ax, ay, az], axis=-1)
    if not jac:
        return d, inv_norm, None, reach

    out = np.empty(d.shape + (_N_PARAMS,))
    out[..., 0] = -h * w_a * w_x
    out[..., 1] = -h * w_a * w_y
    out[..., 2] = -h * w_b + taper_z * tz
    ent_ab = -(w_a * (big_a - log_f) + w_b * (lz - log_f))
    ent_xy = -(w_x * (lx - log_u) + w_y * (ly - log_u))
    out[..., 3] = 0.5 * h * ent_ab
    out[..., 4] = 0.5 * h * w_a * ent_xy
    out[..., 5] = -d_cx * dfx * tz
    out[..., 6] = -d_cy * dfy * tz
    out[..., 7:10] = _cross(g, q)
    out[..., 10:13] = -g @ np.swapaxes(rot, 1, 2)
    if exact:
        out = out * inv_norm[..., None] + d[..., None] * _factor_jacobian(
            theta, rot, q, tz, (cx, cy, cz), (fx, fy), (live_x, live_y), (ax, ay, az), (lx, ly, lz, log_u),
            (w_a, w_b, w_x, w_y), (gfx, gfy, gfz), (dfx, dfy), rho, obliquity, inv_norm)
    return d, inv_norm, out, reach


def _factor_jacobian(theta, rot, q, tz, c, f, live, abs_c, logs, w, gf, df, rho, obliquity, inv_norm) -> np.ndarray:
    """Jacobian (S, N, 13) of the distance factor 1/obliquity, by reverse differentiation
    of :func:`_residuals`' obliquity from the intermediates it passes in."""
    (cx, cy, cz), (fx, fy), (live_x, live_y), (ax, ay, az) = c, f, live, abs_c
    (lx, ly, lz, log_u), (w_a, w_b, w_x, w_y), (gfx, gfy, gfz), (dfx, dfy) = logs, w, gf, df
    e1, e2, kx, ky = theta[:, 3:4], theta[:, 4:5], theta[:, 5:6], theta[:, 6:7]
    a3 = np.exp(theta[:, 2:3])
    ux, uy, uz = np.sign(cx) / ax, np.sign(cy) / ay, np.sign(cz) / az
    t_f = gfx * dfx * kx + gfy * dfy * ky
    gqx, gqy, gqz = gfx / fx, gfy / fy, gfz - t_f / a3  # gradient of (e1/2) log F in the part frame
    norm = np.maximum(np.sqrt(gqx**2 + gqy**2 + gqz**2), 1e-300)
    # Adjoints (b_*) of obliquity = rho * norm, back through the level-set gradient ...
    b_gqx, b_gqy, b_gqz = (rho / norm) * gqx, (rho / norm) * gqy, (rho / norm) * gqz
    b_t = -b_gqz / a3
    b_la3 = b_gqz * t_f / a3
    b_gfx, b_gfy, b_gfz = b_gqx / fx + b_t * dfx * kx, b_gqy / fy + b_t * dfy * ky, b_gqz
    b_dfx, b_dfy = b_t * gfx * kx, b_t * gfy * ky
    b_kx, b_ky = b_t * gfx * dfx, b_t * gfy * dfy
    b_cx, b_cy = np.where(live_x, b_dfx / fx, 0.0), np.where(live_y, b_dfy / fy, 0.0)
    b_fx = -b_gqx * gfx / fx**2 - np.where(live_x, b_dfx * cx / fx**2, 0.0)
    b_fy = -b_gqy * gfy / fy**2 - np.where(live_y, b_dfy * cy / fy**2, 0.0)
    # ... the logistic weights and the log terms ...
    s_a = (b_gfx * w_x * ux + b_gfy * w_y * uy - b_gfz * uz) * w_a * w_b
    s_x = (b_gfx * ux - b_gfy * uy) * w_a * w_x * w_y
    b_logu = s_a * e2 / e1
    b_lx, b_ly, b_lz = s_x + b_logu * w_x, -s_x + b_logu * w_y, -s_a
    b_la1, b_la2 = -b_lx * 2.0 / e2, -b_ly * 2.0 / e2
    b_la3 = b_la3 - b_lz * 2.0 / e1
    b_e1 = -s_a * e2 * log_u / e1**2 - b_lz * lz / e1
    b_e2 = s_a * log_u / e1 - (b_lx * lx + b_ly * ly) / e2
    # ... to the canonical coordinates (through the logs, 1/|c| and rho) ...
    b_cx = b_cx + b_lx * (2.0 / e2) * ux - b_gfx * w_a * w_x / ax**2 + norm * cx / rho
    b_cy = b_cy + b_ly * (2.0 / e2) * uy - b_gfy * w_a * w_y / ay**2 + norm * cy / rho
    b_cz = b_lz * (2.0 / e1) * uz - b_gfz * w_b / az**2 + norm * cz / rho
    # ... and through the taper, cx = qx / fx with fx = 1 + kx qz / a3 while live.
    b_fx = np.where(live_x, b_fx - b_cx * cx / fx, 0.0)
    b_fy = np.where(live_y, b_fy - b_cy * cy / fy, 0.0)
    b_q = np.stack([b_cx / fx, b_cy / fy, b_cz + (b_fx * kx + b_fy * ky) / a3], axis=-1)
    b_la3 = b_la3 - (b_fx * kx + b_fy * ky) * tz
    b_kx, b_ky = b_kx + b_fx * tz, b_ky + b_fy * tz
    scale = np.where((obliquity > _OBLIQUITY[0]) & (obliquity < _OBLIQUITY[1]), -inv_norm**2, 0.0)
    out = np.empty(q.shape[:2] + (_N_PARAMS,))
    out[..., 0:7] = np.stack([b_la1, b_la2, b_la3, b_e1, b_e2, b_kx, b_ky], axis=-1) * scale[..., None]
    b_q = b_q * scale[..., None]
    out[..., 7:10] = _cross(b_q, q)
    out[..., 10:13] = -b_q @ np.swapaxes(rot, 1, 2)
    return out
