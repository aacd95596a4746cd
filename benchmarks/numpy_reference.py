"""A plain-NumPy implementation of one Leite–Lizarralde control period on the 4-DoF Gen3.

This is the baseline the Rust controller is compared with in ``bench_controllers.py``: the same
work as ``uvs.ScenarioController.step`` for a ``leite`` scenario, written the way a NumPy user
would write it, with no uvs call inside ``step``:

* marker features from the four corners (diagonal intersection, shoelace area);
* the desired translation trajectory ``p_vd(t)``, ``ṗ_vd(t)``;
* Leite–Lizarralde Table 1: ``Ĵ_v(θ, p̂_v)`` from ``J⊥(θ; â⊥)`` and ``J_z(θ; â_z)``, the visual
  servo law ``u = Ĵ_v^†[ṗ_vd − K_v(p̂_v − p_vd)]`` with the damped pseudo-inverse, the null-space
  pitch task, the adaptive observer, the adaptation laws of ``â⊥`` and ``â_z``;
* the first-order reference filter (``θ̇_r``, ``θ̈_r``);
* the Slotine–Li torque ``τ = Y_d â_d − K_D σ`` and ``â̇_d = −Γ_d Y_dᵀ σ`` by a recursive
  Newton–Euler pass over the reduced Gen3's four composite bodies (Christoffel-consistent
  Coriolis split, as ``uvs_core::dynamics::slotine_li``) and its transpose for ``Y_dᵀσ``;
* saturation and the explicit-Euler update of every adaptive state.

The arm's bodies (joint frames, axes, composite inertias with the locked joints merged) are read
from the URDF once by :func:`load_chain`, a small ``xml.etree`` parser — outside the timed step.
``tests/test_numpy_reference.py`` checks that this step gives the Rust one's torques.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

#: `q = SEED_SIGN ∘ θ` between the seed's joint convention and the URDF's.
SEED_SIGN = np.array([1.0, 1.0, -1.0, -1.0])
ACTIVE_JOINTS = ("joint_1", "joint_2", "joint_4", "joint_6")
LOCKED_JOINTS = {"joint_3": 0.0, "joint_5": 0.0, "joint_7": 0.0}
#: Damping of the pitch task's scalar pseudo-inverse (``control::leite::PITCH_TASK_DAMPING``).
PITCH_TASK_DAMPING = 1e-2


# --------------------------------------------------------------------------------------------
# URDF → serial chain of composite bodies (construction only)
# --------------------------------------------------------------------------------------------


def _skew(x: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation by ``angle`` about the unit vector ``axis``."""
    k = _skew(axis)
    return np.eye(3) + k * math.sin(angle) + k @ k * (1.0 - math.cos(angle))


def _floats(text: str | None, default: str) -> np.ndarray:
    return np.array([float(v) for v in (text or default).split()])


def _origin(el: ET.Element | None) -> tuple[np.ndarray, np.ndarray]:
    """URDF ``<origin>`` as (R, p) with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    if el is None:
        return np.eye(3), np.zeros(3)
    r, p, y = _floats(el.get("rpy"), "0 0 0")
    rot = (
        _axis_rotation(np.array([0.0, 0.0, 1.0]), y)
        @ _axis_rotation(np.array([0.0, 1.0, 0.0]), p)
        @ _axis_rotation(np.array([1.0, 0.0, 0.0]), r)
    )
    return rot, _floats(el.get("xyz"), "0 0 0")


def _compose(a: tuple, b: tuple) -> tuple[np.ndarray, np.ndarray]:
    return a[0] @ b[0], a[0] @ b[1] + a[1]


def _link_inertia(link: ET.Element) -> tuple[float, np.ndarray, np.ndarray]:
    """(m, h = m c, I about the link origin) of a URDF link."""
    ine = link.find("inertial")
    if ine is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    m = float(ine.find("mass").get("value"))
    i = ine.find("inertia")
    g = {k: float(i.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    ic = np.array(
        [
            [g["ixx"], g["ixy"], g["ixz"]],
            [g["ixy"], g["iyy"], g["iyz"]],
            [g["ixz"], g["iyz"], g["izz"]],
        ]
    )
    rot, c = _origin(ine.find("origin"))
    ic = rot @ ic @ rot.T
    return m, c * m, ic - _skew(c) @ _skew(c) * m


def _to_parent(ine: tuple, x: tuple) -> tuple[float, np.ndarray, np.ndarray]:
    """The inertia about the parent frame origin, in parent axes (``RigidInertia::to_parent``)."""
    m, h, io = ine
    r, p = x
    rh = r @ h
    sp, srh = _skew(p), _skew(rh)
    return m, rh + p * m, r @ io @ r.T - srh @ sp - sp @ srh - sp @ sp * m


@dataclass
class Chain:
    """A serial chain of composite rigid bodies: per body the fixed transform from the parent
    body (``x_r``, ``x_p``), the joint axis and the 10 inertial parameters
    ``[m, hx, hy, hz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]`` about the body origin."""

    x_r: list[np.ndarray]
    x_p: list[np.ndarray]
    axes: list[np.ndarray]
    params: np.ndarray
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))

    @property
    def n(self) -> int:
        return len(self.axes)


def load_chain(
    urdf_text: str,
    base_link: str = "base_link",
    active: tuple[str, ...] = ACTIVE_JOINTS,
    locked: dict[str, float] = LOCKED_JOINTS,
) -> Chain:
    """Walks the URDF tree from ``base_link``: active joints start a new body, fixed and locked
    joints merge their child link into the current body's composite inertia."""
    root = ET.fromstring(urdf_text)
    links = {el.get("name"): el for el in root.findall("link")}
    children: dict[str, list[ET.Element]] = {}
    for j in root.findall("joint"):
        children.setdefault(j.find("parent").get("link"), []).append(j)
    n = len(active)
    x_r: list[np.ndarray] = [np.eye(3)] * n
    x_p: list[np.ndarray] = [np.zeros(3)] * n
    axes: list[np.ndarray] = [np.array([0.0, 0.0, 1.0])] * n
    inertias = [(0.0, np.zeros(3), np.zeros((3, 3))) for _ in range(n)]
    identity = (np.eye(3), np.zeros(3))
    stack: list[tuple[str, int | None, tuple]] = [(base_link, None, identity)]
    while stack:
        name, body, offset = stack.pop()
        if body is not None:
            m, h, io = _to_parent(_link_inertia(links[name]), offset)
            bm, bh, bio = inertias[body]
            inertias[body] = (bm + m, bh + h, bio + io)
        for j in children.get(name, []):
            jname, jtype = j.get("name"), j.get("type")
            child = j.find("child").get("link")
            origin = _origin(j.find("origin"))
            ax = j.find("axis")
            axis = _floats(ax.get("xyz") if ax is not None else None, "1 0 0")
            axis = axis / np.linalg.norm(axis)
            if jname in active:
                b = active.index(jname)
                x_r[b], x_p[b] = _compose(offset, origin)
                axes[b] = axis
                stack.append((child, b, identity))
            elif jtype == "fixed":
                stack.append((child, body, _compose(offset, origin)))
            elif jname in locked:
                motion = (_axis_rotation(axis, locked[jname]), np.zeros(3))
                stack.append((child, body, _compose(offset, _compose(origin, motion))))
            else:
                raise ValueError(f"joint {jname!r} is neither active nor locked")
    params = []
    for m, h, io in inertias:
        params += [m, *h, io[0, 0], io[0, 1], io[0, 2], io[1, 1], io[1, 2], io[2, 2]]
    return Chain(x_r, x_p, axes, np.array(params))


# --------------------------------------------------------------------------------------------
# Spatial algebra and the Slotine–Li recursion (the hot path)
# --------------------------------------------------------------------------------------------


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product (written out: ``np.cross`` costs ~17 µs a call on this machine,
    10× this, and would make the baseline needlessly slow)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _cross_motion(v: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Motion cross product ``v × m`` of 6-vectors ``[ω; v]``."""
    return np.concatenate((_cross(v[:3], m[:3]), _cross(v[:3], m[3:]) + _cross(v[3:], m[:3])))


def _cross_force(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Force cross product ``v ×* f``."""
    return np.concatenate((_cross(v[:3], f[:3]) + _cross(v[3:], f[3:]), _cross(v[:3], f[3:])))


def _inertia_mul(p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Spatial inertia (10 parameters ``p``) times the motion vector ``u``."""
    m, h = p[0], p[1:4]
    io = np.array([[p[4], p[5], p[6]], [p[5], p[7], p[8]], [p[6], p[8], p[9]]])
    return np.concatenate((io @ u[:3] + _cross(h, u[3:]), m * u[3:] - _cross(h, u[:3])))


def _inertia_regressor(u: np.ndarray) -> np.ndarray:
    """The 6×10 matrix ``A(u)`` with ``I(p) u = A(u) p``."""
    w, v = u[:3], u[3:]
    a = np.zeros((6, 10))
    a[3:, 0] = v
    a[:3, 1:4] = -_skew(v)
    a[3:, 1:4] = _skew(w)
    a[0, 4], a[0, 5], a[0, 6] = w
    a[1, 5], a[1, 7], a[1, 8] = w
    a[2, 6], a[2, 8], a[2, 9] = w
    return a


def _motion_to_child(r: np.ndarray, p: np.ndarray, m: np.ndarray) -> np.ndarray:
    return np.concatenate((r.T @ m[:3], r.T @ (m[3:] - _cross(p, m[:3]))))


def slotine_li_and_gradient(
    chain: Chain,
    q: np.ndarray,
    dq: np.ndarray,
    dq_r: np.ndarray,
    ddq_r: np.ndarray,
    params: np.ndarray,
    sigma: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``τ = Y(q, q̇, q̇_r, q̈_r) π = M q̈_r + C(q, q̇) q̇_r + g`` (Christoffel-consistent C) and
    ``Yᵀ σ``, by one forward and one backward recursive Newton–Euler pass."""
    n = chain.n
    xr, xp = [], []
    v = np.zeros(6)
    vr = np.zeros(6)
    ar = np.concatenate((np.zeros(3), -chain.gravity))
    w = np.zeros(6)
    forces = []
    grad = np.empty(10 * n)
    for i in range(n):
        r = chain.x_r[i] @ _axis_rotation(chain.axes[i], q[i])
        p = chain.x_p[i]
        xr.append(r)
        xp.append(p)
        s = np.concatenate((chain.axes[i], np.zeros(3)))
        vj = s * dq[i]
        v = _motion_to_child(r, p, v) + vj
        vr = _motion_to_child(r, p, vr) + s * dq_r[i]
        ar = _motion_to_child(r, p, ar) + s * ddq_r[i] + _cross_motion(vr, vj)
        pi = params[10 * i : 10 * i + 10]
        a = ar + 0.5 * _cross_motion(v, vr)
        f = _inertia_mul(pi, a) + 0.5 * (
            _cross_force(v, _inertia_mul(pi, vr)) + _cross_force(vr, _inertia_mul(pi, v))
        )
        forces.append(f)
        # Yᵀσ: w is the body velocity for joint rates σ; body i contributes K_iᵀ w with
        # K_i π = f_i, i.e. A(a)ᵀw − ½A(v_r)ᵀ(v × w) − ½A(v)ᵀ(v_r × w).
        w = _motion_to_child(r, p, w) + s * sigma[i]
        grad[10 * i : 10 * i + 10] = (
            _inertia_regressor(a).T @ w
            - 0.5 * _inertia_regressor(vr).T @ _cross_motion(v, w)
            - 0.5 * _inertia_regressor(v).T @ _cross_motion(vr, w)
        )
    tau = np.empty(n)
    for i in range(n - 1, -1, -1):
        f = forces[i]
        tau[i] = chain.axes[i] @ f[:3]
        if i > 0:
            rf = xr[i] @ f[3:]
            forces[i - 1] = forces[i - 1] + np.concatenate((xr[i] @ f[:3] + _cross(xp[i], rf), rf))
    return tau, grad


# --------------------------------------------------------------------------------------------
# Leite–Lizarralde Table 1
# --------------------------------------------------------------------------------------------


def damped_pinv(j: np.ndarray, eps: float, lambda_max: float) -> tuple[np.ndarray, float]:
    """Damped right pseudo-inverse ``Jᵀ(JJᵀ + λ²I)⁻¹`` with the Nakamura–Hanafusa damping."""
    jjt = j @ j.T
    smin = math.sqrt(max(np.linalg.eigvalsh(jjt)[0], 0.0))
    lam2 = 0.0 if smin >= eps else lambda_max**2 * (1.0 - (smin / eps) ** 2)
    return j.T @ np.linalg.inv(jjt + lam2 * np.eye(3)), lam2


@dataclass
class LeiteGains:
    k_xy: float
    k_a: float
    k_o: float
    gamma_perp: float
    gamma_z: float
    gamma_d: float
    k_d: np.ndarray
    ref_filter_tau: float
    pinv_eps: float
    pinv_lambda_max: float
    pitch_gain: float
    pitch_d: float
    sample_timeout: float
    tau_limit: np.ndarray
    minus_z: bool


class NumpyLeite:
    """The Leite–Lizarralde controller of a scenario in plain NumPy; :meth:`step` has the
    signature of ``uvs.ScenarioController.step`` (URDF joint state, marker corners)."""

    def __init__(
        self,
        chain: Chain,
        gains: LeiteGains,
        o_c: np.ndarray,
        a_perp0: np.ndarray,
        a_z0: np.ndarray,
        a_d0: np.ndarray,
        translation: dict,
        dt: float,
    ) -> None:
        self.chain = chain
        self.g = gains
        self.o_c = np.asarray(o_c, dtype=float)
        self.dt = dt
        self.tr = translation
        self.a_perp = np.array(a_perp0, dtype=float)
        self.a_z = np.array(a_z0, dtype=float)
        self.a_d = np.array(a_d0, dtype=float)
        self.p_hat = np.zeros(2)
        self.p_v = np.zeros(3)
        self.sample_time = -math.inf
        self.initialized = False
        self.vision_ok = False
        self.u = np.zeros(4)
        self.dq_r = np.zeros(4)
        self.e_o = np.zeros(2)

    # -- trajectory and features ------------------------------------------------------------

    def desired(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The translation trajectory ``p_vd(t)``, ``ṗ_vd(t)``."""
        tr = self.tr
        w = 2.0 * math.pi / tr["period_s"]
        s, c = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(0.5 * w * t), math.cos(0.5 * w * t)
        (cx, cy), (ax, ay), a0, rho = tr["center"], tr["amplitude"], tr["area"], tr["area_ratio"]
        p = np.array([cx + ax * s, cy + ay * (1.0 - c), a0 * (1.0 + rho * s2)])
        dp = np.array([ax * w * c, ay * w * s, a0 * rho * 0.5 * w * c2])
        return p, dp

    @staticmethod
    def features(corners: np.ndarray) -> np.ndarray:
        """``[centroid (diagonal intersection), area (shoelace)]`` of the marker quadrilateral."""
        c = np.asarray(corners, dtype=float)
        p, r = c[0], c[2] - c[0]
        q, s = c[1], c[3] - c[1]
        den = r[0] * s[1] - r[1] * s[0]
        if abs(den) < 1e-12:
            raise ValueError("frame: degenerate marker corners")
        tt = ((q - p)[0] * s[1] - (q - p)[1] * s[0]) / den
        centre = p + r * tt
        nxt = np.roll(c, -1, axis=0)
        area = 0.5 * abs(np.sum(c[:, 0] * nxt[:, 1] - c[:, 1] * nxt[:, 0]))
        return np.array([centre[0], centre[1], area])

    # -- Table 1 ----------------------------------------------------------------------------

    def _jacobians(self, th: np.ndarray):
        """``J⊥(θ; â⊥)`` (2×4), ``J_z(θ; â_z)`` (4,) and the trigonometric abbreviations."""
        sg = -1.0 if self.g.minus_z else 1.0
        s1, c1 = math.sin(th[0]), math.cos(th[0])
        s2, c2 = math.sin(th[1]), math.cos(th[1])
        s24, c24 = math.sin(th[1] - th[2]), math.cos(th[1] - th[2])
        s246, c246 = math.sin(th[1] - th[2] - th[3]), math.cos(th[1] - th[2] - th[3])
        a = self.a_perp
        jp = np.array(
            [
                [
                    -a[0] * s1 * s2 - a[1] * s1 * s24 - a[2] * s1 * s246
                    - a[3] * c1 * s2 - a[4] * c1 * s24 - a[5] * c1 * s246,
                    a[0] * c1 * c2 + a[1] * c1 * c24 + a[2] * c1 * c246
                    - a[3] * s1 * c2 - a[4] * s1 * c24 - a[5] * s1 * c246,
                    -a[1] * c1 * c24 - a[2] * c1 * c246 + a[4] * s1 * c24 + a[5] * s1 * c246,
                    -a[2] * c1 * c246 + a[5] * s1 * c246,
                ],
                [
                    a[3] * s1 * s2 + a[4] * s1 * s24 + a[5] * s1 * s246
                    - a[0] * c1 * s2 - a[1] * c1 * s24 - a[2] * c1 * s246,
                    -a[3] * c1 * c2 - a[4] * c1 * c24 - a[5] * c1 * c246
                    - a[0] * s1 * c2 - a[1] * s1 * c24 - a[2] * s1 * c246,
                    a[4] * c1 * c24 + a[5] * c1 * c246 + a[1] * s1 * c24 + a[2] * s1 * c246,
                    a[5] * c1 * c246 + a[2] * s1 * c246,
                ],
            ]
        )  # fmt: skip
        jp[1] *= sg
        z = self.a_z
        jz = sg * np.array(
            [0.0, -z[0] * s2 - z[1] * s24 - z[2] * s246, z[1] * s24 + z[2] * s246, z[2] * s246]
        )
        trig = (s1, c1, s2, c2, s24, c24, s246, c246, sg)
        return jp, jz, trig

    @staticmethod
    def _regressors(trig, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``Y⊥(θ, u)`` (2×6) and ``Y_z(θ, u)`` (3,)."""
        s1, c1, s2, c2, s24, c24, s246, c246, sg = trig
        u24, u246 = u[1] - u[2], u[1] - u[2] - u[3]
        yp = np.array(
            [
                [
                    -s2 * s1 * u[0] + c2 * c1 * u[1],
                    -s24 * s1 * u[0] + c24 * c1 * u24,
                    -s246 * s1 * u[0] + c246 * c1 * u246,
                    -s2 * c1 * u[0] - s1 * c2 * u[1],
                    -s24 * c1 * u[0] - c24 * s1 * u24,
                    -s246 * c1 * u[0] - s1 * c246 * u246,
                ],
                [
                    -c1 * s2 * u[0] - c2 * s1 * u[1],
                    -s24 * c1 * u[0] - c24 * s1 * u24,
                    -s246 * c1 * u[0] - c246 * s1 * u246,
                    s2 * s1 * u[0] - c2 * c1 * u[1],
                    s24 * s1 * u[0] - c24 * c1 * u24,
                    s246 * s1 * u[0] - c246 * c1 * u246,
                ],
            ]
        )
        yp[1] *= sg
        yz = sg * np.array([-s2 * u[1], -s24 * u24, -s246 * u246])
        return yp, yz

    def _pitch(self, th: np.ndarray, proj: np.ndarray, u1: np.ndarray) -> np.ndarray:
        phi = th[1] - th[2] - th[3]
        j2 = np.array([0.0, 1.0, -1.0, -1.0])
        j2_hat = j2 @ (np.eye(4) - proj)
        gain = j2_hat @ j2_hat + PITCH_TASK_DAMPING
        err = -self.g.pitch_gain * (phi - self.g.pitch_d) - j2 @ u1
        return j2_hat * (err / gain)

    def step(self, t: float, q, dq, frame=None) -> np.ndarray:
        """One control period: ``q``, ``dq`` URDF joint state, ``frame`` ``None`` or
        ``(t_capture, corners (4, 2))``; returns the URDF joint torques."""
        g, dt = self.g, self.dt
        th = SEED_SIGN * np.asarray(q, dtype=float)
        dth = SEED_SIGN * np.asarray(dq, dtype=float)
        p_vd, dp_vd = self.desired(t)
        if frame is not None:
            ts, corners = frame
            self.p_v = self.features(corners)
            self.sample_time = float(ts)
            if not self.initialized:
                self.p_hat = self.p_v[:2].copy()
                self.initialized = True
        self.vision_ok = self.initialized and t - self.sample_time <= g.sample_timeout
        prev_u = self.u
        d_p_hat = np.zeros(2)
        d_a_perp = np.zeros(6)
        d_a_z = np.zeros(3)
        if self.vision_ok:
            p_v = self.p_v
            jp, jz, trig = self._jacobians(th)
            r = math.sqrt(p_v[2])
            d = self.p_hat - self.o_c
            jv = np.vstack(((jp - np.outer(d, jz)) * r, jz * (-2.0 * p_v[2] * r)))
            pinv, _ = damped_pinv(jv, g.pinv_eps, g.pinv_lambda_max)
            e = np.array([self.p_hat[0], self.p_hat[1], p_v[2]]) - p_vd
            u = pinv @ (dp_vd - np.array([g.k_xy * e[0], g.k_xy * e[1], g.k_a * e[2]]))
            if g.pitch_gain > 0.0:
                u = u + self._pitch(th, pinv @ jv, u)
            e_xy = p_v[:2] - p_vd[:2]
            e_o = self.p_hat - p_v[:2]
            e_a = p_v[2] - p_vd[2]
            self.e_o = e_o
            cc = p_v[:2] - self.o_c + e_xy
            d_p_hat = (jp @ u - cc * (jz @ u)) * r - g.k_o * e_o + g.k_xy * e_xy
            yp, yz = self._regressors(trig, u)
            err = np.array([e_xy[0] - e_o[0], e_xy[1] - e_o[1], e_a])
            d_a_perp = g.gamma_perp * (yp.T @ (err[:2] * r))
            col = np.array([r * (p_v[0] - self.o_c[0]), r * (p_v[1] - self.o_c[1]), 2 * p_v[2] * r])
            d_a_z = -g.gamma_z * (yz * (col @ err))
            self.u = u
        else:
            self.u = (
                self._pitch(th, np.zeros((4, 4)), np.zeros(4)) if g.pitch_gain > 0 else np.zeros(4)
            )
        if g.ref_filter_tau > 0.0:
            dq_r = self.dq_r
            ddq_r = (self.u - dq_r) / g.ref_filter_tau
        else:
            dq_r = self.u
            ddq_r = (self.u - prev_u) / dt
        sigma = dth - dq_r
        tq, grad = slotine_li_and_gradient(
            self.chain,
            SEED_SIGN * th,
            SEED_SIGN * dth,
            SEED_SIGN * dq_r,
            SEED_SIGN * ddq_r,
            self.a_d,
            SEED_SIGN * sigma,
        )
        tau = SEED_SIGN * tq - g.k_d * sigma
        if not np.all(np.isfinite(tau)):
            raise ValueError("torque law produced a non-finite torque")
        tau = np.clip(tau, -g.tau_limit, g.tau_limit)
        self.p_hat = self.p_hat + d_p_hat * dt
        self.a_perp = self.a_perp + d_a_perp * dt
        self.a_z = self.a_z + d_a_z * dt
        self.a_d = self.a_d - dt * g.gamma_d * grad
        self.dq_r = dq_r + ddq_r * dt if g.ref_filter_tau > 0.0 else self.u
        return SEED_SIGN * tau


def leite_from_scenario(
    scenario: dict, urdf_text: str, a_perp0, a_z0, a_d0, center, area
) -> NumpyLeite:
    """A :class:`NumpyLeite` with a ``leite`` scenario's gains and camera centre, the given
    initial estimates, and the translation trajectory around ``center`` (px) / ``area`` (px²)."""
    c = scenario["controller"]
    cam = scenario["camera"]
    gains = LeiteGains(
        k_xy=c["k_xy"],
        k_a=c["k_a"],
        k_o=c["k_o"],
        gamma_perp=c["gamma_perp"],
        gamma_z=c["gamma_z"],
        gamma_d=c["gamma_d"],
        k_d=np.array(c["k_d"], dtype=float),
        ref_filter_tau=c["ref_filter_tau"],
        pinv_eps=c["pinv_eps"],
        pinv_lambda_max=c["pinv_lambda_max"],
        pitch_gain=c["pitch_gain"],
        pitch_d=c.get("pitch_d", 0.0),
        sample_timeout=c.get("sample_timeout", 0.1),
        tau_limit=np.array(scenario["robot"].get("tau_limit", [39.0, 39.0, 39.0, 9.0])),
        minus_z=c["optical_axis"] == "-z",
    )
    tr = scenario["trajectory"]
    translation = {
        "center": tuple(tr.get("center_px") or center),
        "amplitude": tuple(tr["amplitude_px"]),
        "area": tr.get("area_px2") or area,
        "area_ratio": tr["area_ratio"],
        "period_s": tr["period_s"],
    }
    o_c = np.array([cam["width"] / 2.0, cam["height"] / 2.0])
    return NumpyLeite(
        load_chain(urdf_text),
        gains,
        o_c,
        a_perp0,
        a_z0,
        a_d0,
        translation,
        scenario.get("dt", 1e-3),
    )


# --------------------------------------------------------------------------------------------
# A matched pair (Rust controller, NumPy controller) and a stream of inputs
# --------------------------------------------------------------------------------------------


def synthetic_inputs(scenario: dict, steps: int, frame_every: int = 17) -> list[tuple]:
    """``(t, q, dq, frame)`` for ``steps`` periods: a smooth joint motion around the scenario's
    initial configuration and, every ``frame_every`` periods, a frame (captured 10 ms earlier)
    of a marker quadrilateral drifting and growing in the image."""
    dt = scenario.get("dt", 1e-3)
    q0 = np.array(scenario["robot"]["initial_q"], dtype=float)
    cam = scenario["camera"]
    cx, cy = cam["width"] / 2.0, cam["height"] / 2.0
    out = []
    for k in range(steps):
        t = k * dt
        w = np.array([1.1, 0.7, 1.3, 0.9])
        q = q0 + 0.05 * np.sin(w * t)
        dq = 0.05 * w * np.cos(w * t)
        frame = None
        if k % frame_every == 0:
            tc = max(t - 0.01, 0.0)
            h = 20.0 * (1.0 + 0.1 * tc)
            c = np.array([cx - 40.0 + 30.0 * tc, cy + 25.0 - 20.0 * tc])
            rot = 0.3 + 0.2 * tc
            r = np.array([[math.cos(rot), -math.sin(rot)], [math.sin(rot), math.cos(rot)]])
            sq = np.array([[-h, h], [h, h], [h, -h], [-h, -h]]) @ r.T
            frame = (tc, c + sq)
        out.append((t, q, dq, frame))
    return out


#: The printed law's absolute gains (leite-translation before the robust law became the default).
PRINTED_GAINS = {
    "gamma_perp": 0.1,
    "gamma_z": 2e-9,
    "pinv_eps": 1.0,
    "pinv_lambda_max": 0.5,
    "pitch_d": 0.0,
}


def leite_pair(scenario: dict, urdf_text: str, rust_factory, params_scale: float = 1.2):
    """A Rust controller built by ``rust_factory(scenario)`` and a :class:`NumpyLeite` with the
    same initial estimates: the scenario is pinned to explicit initial dynamics
    (``params_scale`` × the URDF's composite parameters) and an explicit trajectory centre and
    area, the camera estimates are read from the Rust controller before its first step."""
    s = dict(scenario)
    # The NumPy reference is Table 1 as printed: pin the Rust law to it (the robust form is the
    # default since issue 10), with the printed law's absolute gains where the scenario has none.
    c = dict(s["controller"])
    c["law"] = "printed"
    for k, v in PRINTED_GAINS.items():
        c.setdefault(k, v)
    s["controller"] = c
    # Nor does it model the law-independent joint-limit shield of the safety layer.
    safety = dict(s.get("safety") or {})
    safety["joint_limit_shield"] = False
    s["safety"] = safety
    chain = load_chain(urdf_text)
    est = dict(s["estimates"])
    est["dynamics"] = list(chain.params * params_scale)
    s["estimates"] = est
    tr = dict(s["trajectory"])
    cam = s["camera"]
    tr["center_px"] = tr["center_px"] or [cam["width"] / 2.0 - 30.0, cam["height"] / 2.0 + 20.0]
    tr["area_px2"] = tr["area_px2"] or 1800.0
    s["trajectory"] = tr
    rust = rust_factory(s)
    e0 = np.asarray(rust.state["estimates"], dtype=float)
    npc = leite_from_scenario(
        s, urdf_text, e0[:6], e0[6:9], est["dynamics"], tr["center_px"], tr["area_px2"]
    )
    return s, rust, npc
