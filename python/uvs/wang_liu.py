"""Wang & Liu, *Uncalibrated Dynamic Visual Tracking of Manipulators*: kinematic/vision kernels.

Thin wrappers of the Rust kernels in ``uvs._core`` (``wl_*``). Conventions:

* ``theta`` is the 11-vector (m11, m12, m13, m14, m21, m22, m23, m24, m31, m32, m33) of the
  projection matrix M (3x4) whose entry ``m34`` is fixed (pass it explicitly);
* ``x`` are base-frame point positions (3,) or (k, 3) (the homogeneous 1 is implicit),
  ``jacobians`` the (k, 3, n) position Jacobians (``xdot_i = J_i qdot``), ``y`` the image points
  (k, 2) in pixels;
* ``dtheta = theta_hat - theta``.

Every function takes float64 arrays (lists accepted), returns float64 arrays and raises
``ValueError`` naming the offending argument.
"""

from __future__ import annotations

import numpy as np

from uvs import _core

__all__ = [
    "WangLiuKinematics",
    "ImageVelocityEstimator",
    "theta_from_m",
    "m_from_theta",
    "normalize_m",
    "depth",
    "project",
    "interaction_matrix",
    "combined_q",
    "regressor_d",
    "pinv",
    "nominal_references",
    "bracket_regressor",
    "regressor_y",
    "regressor_l",
    "regressor_w",
    "projection_error",
    "singularity_measure",
    "potential_gradient",
    "potential_value",
    "gamma_from_regressor_scale",
]

WangLiuKinematics = _core.WangLiuKinematics
"""The kinematic/vision part of Wang & Liu (Rust ``uvs_core::wang_liu::WangLiu``), without the
robot dynamics; ``uvs.WangLiuController`` is the whole law (eqs. (32)–(34)) built from a scenario.

``WangLiuKinematics(k, n, m34, theta0, lambda_, k1, k2, k3, gamma, b1, b2, eta, gamma_u,
epsilon, phi, qddot_r_tau=0.005, law="implementable", damping_band=1e-3, singular_tol=1e-7)``:
``k1`` scalar or (n,), ``gamma``/``b2`` scalar or (11,) diagonals, ``b1`` scalar or (2,) (B1 is
2x2), ``k3`` the scalar alpha of K3 = alpha I, ``eta, gamma_u, epsilon, phi`` the potential
(26)-(27). Per period call ``step(x, jacobians, y, y_dot, qdot, y_d, yd_dot, dt)``, read
``qdot_r``, ``qddot_r`` (filtered derivative), ``s_q``, compute ``f_phi = F(q, qdot, qdot_r,
qddot_r) phi_hat`` and get eq. (34) from ``torque(f_phi)``. Diagnostics: ``theta_hat``,
``theta_rate``, ``image_torque``, ``h_hat``, ``depths``, ``projection_errors``, ``image_errors``,
``potential_state``, ``pinv_state``. Bad arguments raise ``ValueError`` naming the argument; a
period the law cannot compute from valid arguments (a point the estimate puts behind the camera,
a singular Q_hat, a diverging estimate) raises ``uvs.ControllerError`` (a ``RuntimeError``).
"""

ImageVelocityEstimator = _core.ImageVelocityEstimator
"""Alpha-beta-gamma image-velocity estimator: ``ImageVelocityEstimator(k, xi=0.6,
max_gap=0.25, max_extrapolation=0.25, start="rest")``; ``update(t_capture, y)`` per frame
(y (k, 2)), ``estimate(t) -> (y_hat, ydot_hat)`` extrapolated to the controller time (latency
compensated). ``start="rest"`` starts from zero velocity and acceleration, ``"differences"``
from finite differences of the first samples (docs/theory.md, R12 of the Wang & Liu law).
"""


def theta_from_m(m) -> np.ndarray:
    """Parameter vector theta (11,) of M (3, 4) in the printed order; m34 is dropped."""
    return _core.wl_theta_from_m(m)


def m_from_theta(theta, m34: float) -> np.ndarray:
    """Projection matrix M (3, 4) from theta and the fixed m34."""
    return _core.wl_m_from_theta(theta, m34)


def normalize_m(m, m34: float) -> np.ndarray:
    """Property 1: M rescaled so that its entry (2, 3) equals ``m34``."""
    return _core.wl_normalize_m(m, m34)


def depth(theta, m34: float, x) -> float:
    """Eq. (3): depth c_z = m3^T [x; 1]."""
    return _core.wl_depth(theta, m34, x)


def project(theta, m34: float, x) -> np.ndarray:
    """Eq. (2): image point y = P [x; 1] / c_z (error if the point is behind the camera)."""
    return _core.wl_project(theta, m34, x)


def interaction_matrix(theta, m34: float, y) -> np.ndarray:
    """Eq. (5): depth-independent interaction matrix A = P - y m3^T (2, 4)."""
    return _core.wl_interaction_matrix(theta, m34, y)


def combined_q(theta, m34: float, y, jacobians) -> np.ndarray:
    """Eq. (6): stacked depth-independent image Jacobian Q (2k, n), blocks A_i J_i."""
    return _core.wl_combined_q(theta, m34, y, jacobians)


def regressor_d(rho, y) -> np.ndarray:
    """Eq. (8): D(rho, y) (2, 11) with A rho = D theta - m34 rho_4 y (exact for rho_4 = 0)."""
    return _core.wl_regressor_d(rho, y)


def pinv(q) -> np.ndarray:
    """Eqs. (15)-(16): Moore-Penrose pseudo-inverse (n, 2k) of q (2k, n), left inverse for
    2k >= n and right inverse for 2k < n, damped only within 1e-3 of singularity."""
    return _core.wl_pinv(q)


def nominal_references(theta_hat, m34, x, jacobians, y, y_dot, y_d, yd_dot, qdot, lambda_):
    """Eqs. (11)-(17). Returns a dict: ``dy`` (12), ``ydot_r`` (11), ``s_y`` (13) (k, 2),
    ``depth_hat`` (k,), ``h_hat`` (14) with estimated depths (2k,), ``qdot_r`` (15) and
    ``s_q`` (17) (n,)."""
    return _core.wl_nominal_references(
        theta_hat, m34, x, jacobians, y, y_dot, y_d, yd_dot, qdot, lambda_
    )


def bracket_regressor(x, jacobians, y, w, qdot) -> np.ndarray:
    """Eq. (20) bracket: G (2k, 11) with Q_hat qdot - z_r = h + G dtheta; w = ydot_r with
    true depths in h, or w = ydot with the estimated depths."""
    return _core.wl_bracket_regressor(x, jacobians, y, w, qdot)


def regressor_y(theta_hat, m34, x, jacobians, y, w, qdot, k3) -> np.ndarray:
    """Eq. (21): Y (11, 2k) = -G^T Pi K3, so s_q^T Q_hat^T K3 h = h^T Pi K3 h - dtheta^T Y h."""
    return _core.wl_regressor_y(theta_hat, m34, x, jacobians, y, w, qdot, k3)


def regressor_l(theta_hat, m34, x, jacobians, y, s_y, k3) -> np.ndarray:
    """Eq. (22): L (n, 11) with -Q_hat^T K3 [(cz_hat_i - cz_i) s_iy] = L dtheta."""
    return _core.wl_regressor_l(theta_hat, m34, x, jacobians, y, s_y, k3)


def regressor_w(x, y) -> np.ndarray:
    """Eq. (31): W (2, 11) with e = W dtheta."""
    return _core.wl_regressor_w(x, y)


def projection_error(theta_hat, m34, x, y) -> np.ndarray:
    """Eq. (28): estimated projection error e = cz_hat y - P_hat [x; 1] (2,)."""
    return _core.wl_projection_error(theta_hat, m34, x, y)


def singularity_measure(theta) -> float:
    """p(theta) = det of the left 3x3 block of M (our choice for the seed's undefined p)."""
    return _core.wl_singularity_measure(theta)


def potential_gradient(theta, eta, gamma, epsilon, phi) -> np.ndarray:
    """Eqs. (26)-(27): the potential force dU/dtheta (11,), zero for |p| > epsilon."""
    return _core.wl_potential_gradient(theta, eta, gamma, epsilon, phi)


def potential_value(theta, eta, gamma, epsilon, phi) -> float:
    """U(theta) whose gradient is eq. (26) (continuous, 0 for |p| > epsilon)."""
    return _core.wl_potential_value(theta, eta, gamma, epsilon, phi)


def gamma_from_regressor_scale(x, y, kappa: float) -> np.ndarray:
    """Tuning aid for eq. (32): diagonal Gamma (11,) with Gamma_j = sum_i |W_i[:, j]|^2 / kappa
    over sample points x (k, 3), y (k, 2); then kappa*b1 sets the projection-error descent rate
    and kappa*k3 the tracking-driven adaptation rate."""
    return _core.wl_gamma_from_regressor_scale(x, y, kappa)
