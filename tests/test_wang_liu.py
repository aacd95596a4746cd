"""Wang & Liu kernels (uvs.wang_liu) against an independent NumPy implementation.

The reference below is written from the derivations in docs/theory.md (Wang & Liu section),
not from the Rust code: dense NumPy algebra (np.linalg.pinv, explicit block matrices).
"""

from __future__ import annotations

import numpy as np
import pytest

import uvs
from uvs import wang_liu as wl

# ---------------------------------------------------------------- independent reference


def np_m(theta, m34):
    return np.append(np.asarray(theta, float), m34).reshape(3, 4)


def np_depth(theta, m34, x):
    return np_m(theta, m34)[2] @ np.append(x, 1.0)


def np_project(theta, m34, x):
    p = np_m(theta, m34) @ np.append(x, 1.0)
    return p[:2] / p[2]


def np_a(theta, m34, y):
    m = np_m(theta, m34)
    return m[:2] - np.outer(y, m[2])


def np_q(theta, m34, ys, jacs):
    return np.vstack([np_a(theta, m34, y)[:, :3] @ j for y, j in zip(ys, jacs, strict=True)])


def np_d(rho, y):
    """A(theta) rho - (-m34 rho4 y) written as a matrix acting on theta."""
    d = np.zeros((2, 11))
    d[0, 0:4] = rho
    d[1, 4:8] = rho
    d[0, 8:11] = -y[0] * rho[:3]
    d[1, 8:11] = -y[1] * rho[:3]
    return d


def np_sel(x):
    s = np.zeros(11)
    s[8:11] = x
    return s


def np_g(xs, jacs, ys, ws, qdot):
    blocks = []
    for x, j, y, w in zip(xs, jacs, ys, ws, strict=True):
        xdot = j @ qdot
        blocks.append(np_d(np.append(xdot, 0.0), y) - np.outer(w, np_sel(x)))
    return np.vstack(blocks)


def np_potential_slope(p, eta, gamma, eps, phi):
    ap = abs(p)
    if ap > eps:
        return 0.0
    if ap >= eps - phi:
        b = eps - phi
        eb = np.exp(eta * b * b)
        a = 2 * eta * eb / (eb - 1 + gamma) ** 2
        return -(a / phi) * (eps - ap) * p
    ex = np.exp(eta * p * p)
    return -2 * eta * p * ex / (ex - 1 + gamma) ** 2


# ---------------------------------------------------------------- random consistent scenes


def random_camera(rng, m34):
    au = rng.uniform(800, 2000)
    k = np.array([[au, 0, rng.uniform(200, 400)], [0, au * 1.02, rng.uniform(150, 350)], [0, 0, 1]])
    w = rng.uniform(-1.5, 1.5, 3)
    th = np.linalg.norm(w)
    kx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / th
    r = np.eye(3) + np.sin(th) * kx + (1 - np.cos(th)) * kx @ kx
    t = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(2, 3)])
    m = k @ np.hstack([r, t[:, None]])
    m = m * (m34 / m[2, 3])
    return np.append(m[:2].ravel(), m[2, :3])


def scene(rng, k, n, rel=0.3):
    m34 = rng.uniform(0.5, 3.0)
    theta = random_camera(rng, m34)
    while True:
        theta_hat = theta * (1 + rel * rng.uniform(-1, 1, 11))
        xs = rng.uniform(-0.5, 0.5, (k, 3))
        if all(np_depth(theta_hat, m34, x) > 0.05 * m34 for x in xs):
            break
    jacs = rng.uniform(-1, 1, (k, 3, n))
    qdot = rng.uniform(-1, 1, n)
    ys = np.array([np_project(theta, m34, x) for x in xs])
    ydot = np.array(
        [
            np_a(theta, m34, y)[:, :3] @ j @ qdot / np_depth(theta, m34, x)
            for x, j, y in zip(xs, jacs, ys, strict=True)
        ]
    )
    return m34, theta, theta_hat, xs, jacs, qdot, ys, ydot


SIZES = [(1, 1), (1, 3), (2, 4), (4, 4), (3, 7), (8, 7), (2, 3), (5, 2)]

# ---------------------------------------------------------------- tests


@pytest.mark.parametrize("seed", range(5))
def test_basic_kernels_match_numpy(seed):
    rng = np.random.default_rng(seed)
    m34, theta, theta_hat, xs, jacs, qdot, ys, ydot = scene(rng, 3, 4)
    m = np_m(theta, m34)
    np.testing.assert_allclose(wl.theta_from_m(m), theta)
    np.testing.assert_allclose(wl.m_from_theta(theta, m34), m)
    np.testing.assert_allclose(wl.normalize_m(3.0 * m, m34), m, rtol=1e-12)
    for x, y in zip(xs, ys, strict=True):
        assert wl.depth(theta_hat, m34, x) == pytest.approx(np_depth(theta_hat, m34, x), rel=1e-12)
        np.testing.assert_allclose(wl.project(theta, m34, x), np_project(theta, m34, x), rtol=1e-12)
        np.testing.assert_allclose(
            wl.interaction_matrix(theta_hat, m34, y), np_a(theta_hat, m34, y), rtol=1e-12
        )
        np.testing.assert_allclose(
            wl.projection_error(theta_hat, m34, x, y),
            -np_a(theta_hat, m34, y) @ np.append(x, 1.0),
            rtol=1e-9,
            atol=1e-9,
        )
        np.testing.assert_allclose(wl.regressor_w(x, y), -np_d(np.append(x, 1.0), y))
        # e = W dtheta (eq. 31)
        np.testing.assert_allclose(
            wl.projection_error(theta_hat, m34, x, y),
            wl.regressor_w(x, y) @ (theta_hat - theta),
            rtol=1e-8,
            atol=1e-8,
        )
    np.testing.assert_allclose(
        wl.combined_q(theta_hat, m34, ys, jacs),
        np_q(theta_hat, m34, ys, jacs),
        rtol=1e-12,
        atol=1e-9,
    )


@pytest.mark.parametrize("seed", range(5))
def test_regressor_d_property2(seed):
    rng = np.random.default_rng(10 + seed)
    m34 = rng.uniform(0.5, 2)
    th = random_camera(rng, m34)
    y = rng.uniform(0, 600, 2)
    rho = rng.uniform(-1, 1, 4)
    d = wl.regressor_d(rho, y)
    np.testing.assert_allclose(d, np_d(rho, y))
    # affine: A rho = D theta - m34 rho4 y
    np.testing.assert_allclose(np_a(th, m34, y) @ rho, d @ th - m34 * rho[3] * y, rtol=1e-9)


@pytest.mark.parametrize(("k", "n"), SIZES)
def test_pinv_matches_numpy_for_both_shapes(k, n):
    rng = np.random.default_rng(100 * k + n)
    q = rng.uniform(-50, 50, (2 * k, n))
    np.testing.assert_allclose(wl.pinv(q), np.linalg.pinv(q), rtol=1e-8, atol=1e-11)


@pytest.mark.parametrize(("k", "n"), SIZES)
def test_nominal_references_and_y_l_regressors_match_numpy(k, n):
    rng = np.random.default_rng(1000 * k + n)
    m34, theta, theta_hat, xs, jacs, qdot, ys, ydot = scene(rng, k, n)
    y_d = ys + rng.uniform(-20, 20, (k, 2))
    yd_dot = rng.uniform(-10, 10, (k, 2))
    lam, k3 = 1.7, 0.8
    out = wl.nominal_references(theta_hat, m34, xs, jacs, ys, ydot, y_d, yd_dot, qdot, lam)
    dy = ys - y_d
    ydot_r = yd_dot - lam * dy
    s_y = ydot - ydot_r
    czh = np.array([np_depth(theta_hat, m34, x) for x in xs])
    cz = np.array([np_depth(theta, m34, x) for x in xs])
    qh = np_q(theta_hat, m34, ys, jacs)
    qp = np.linalg.pinv(qh)
    z_r = (czh[:, None] * ydot_r).ravel()
    qdot_r = qp @ z_r
    np.testing.assert_allclose(out["dy"], dy)
    np.testing.assert_allclose(out["ydot_r"], ydot_r)
    np.testing.assert_allclose(out["s_y"], s_y, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out["depth_hat"], czh)
    np.testing.assert_allclose(out["h_hat"], (czh[:, None] * s_y).ravel(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out["qdot_r"], qdot_r, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(out["s_q"], qdot - qdot_r, rtol=1e-7, atol=1e-9)
    s_q = qdot - qdot_r
    proj = qh @ qp
    dth = theta_hat - theta
    # eq. (20)-(21), seed form (true depths, w = ydot_r) and implementable (estimated, w = ydot)
    for w, depths in ((ydot_r, cz), (ydot, czh)):
        h = (depths[:, None] * s_y).ravel()
        g = np_g(xs, jacs, ys, w, qdot)
        np.testing.assert_allclose(
            wl.bracket_regressor(xs, jacs, ys, w, qdot), g, rtol=1e-10, atol=1e-9
        )
        y_ref = -k3 * g.T @ proj
        y_rs = wl.regressor_y(theta_hat, m34, xs, jacs, ys, w, qdot, k3)
        np.testing.assert_allclose(y_rs, y_ref, rtol=1e-6, atol=1e-8 * np.abs(y_ref).max())
        lhs = k3 * s_q @ qh.T @ h
        rhs = k3 * h @ proj @ h - dth @ y_rs @ h
        assert lhs == pytest.approx(rhs, rel=1e-6, abs=1e-6)
    # eq. (22)
    l_rs = wl.regressor_l(theta_hat, m34, xs, jacs, ys, s_y, k3)
    s_mat = np.vstack([np.outer(s, np_sel(x)) for s, x in zip(s_y, xs, strict=True)])
    np.testing.assert_allclose(l_rs, -k3 * qh.T @ s_mat, rtol=1e-9, atol=1e-9)
    lhs = -k3 * qh.T @ (((czh - cz)[:, None]) * s_y).ravel()
    np.testing.assert_allclose(l_rs @ dth, lhs, rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize("seed", range(4))
def test_potential_gradient_matches_numpy_and_finite_differences(seed):
    rng = np.random.default_rng(50 + seed)
    theta = rng.uniform(-1.5, 1.5, 11)
    m = np_m(theta, 1.0)
    p = np.linalg.det(m[:, :3])
    assert wl.singularity_measure(theta) == pytest.approx(p, rel=1e-10)
    eps = 1.5 * max(abs(p), 0.1)
    phi = 0.4 * eps
    eta, gamma = 0.7, 0.4
    # dp/dtheta: cofactors (np.linalg.inv based)
    cof = np.linalg.det(m[:, :3]) * np.linalg.inv(m[:, :3]).T
    dp = np.zeros(11)
    dp[0:3], dp[4:7], dp[8:11] = cof[0], cof[1], cof[2]
    ref = np_potential_slope(p, eta, gamma, eps, phi) * dp
    got = wl.potential_gradient(theta, eta, gamma, eps, phi)
    np.testing.assert_allclose(got, ref, rtol=1e-8, atol=1e-12)
    h = 1e-6
    fd = np.array(
        [
            (
                wl.potential_value(theta + h * e, eta, gamma, eps, phi)
                - wl.potential_value(theta - h * e, eta, gamma, eps, phi)
            )
            / (2 * h)
            for e in np.eye(11)
        ]
    )
    np.testing.assert_allclose(fd, got, rtol=1e-4, atol=1e-6)
    # zero beyond epsilon
    assert not np.any(wl.potential_gradient(theta, eta, gamma, 0.5 * abs(p), 0.1 * abs(p)))


def test_bad_input_raises_value_error_naming_the_argument():
    rng = np.random.default_rng(7)
    m34, theta, theta_hat, xs, jacs, qdot, ys, ydot = scene(rng, 2, 3)
    with pytest.raises(ValueError, match="^theta:"):
        wl.depth(theta[:10], m34, xs[0])
    with pytest.raises(ValueError, match="^x:"):
        wl.project(theta, m34, [0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="^x: point is not in front"):
        wl.project(theta, m34, -1e3 * theta[8:11] / np.dot(theta[8:11], theta[8:11]))
    with pytest.raises(ValueError, match="^jacobians:"):
        wl.combined_q(theta, m34, ys, jacs[:, :2, :])
    with pytest.raises(ValueError, match=r"^jacobians: expected shape \(1, 3, n\)"):
        wl.combined_q(theta, m34, ys[:1], jacs)
    with pytest.raises(ValueError, match="^y_dot:"):
        wl.nominal_references(theta_hat, m34, xs, jacs, ys, ydot[:1], ys, ydot, qdot, 1.0)
    with pytest.raises(ValueError, match="^qdot:"):
        wl.nominal_references(theta_hat, m34, xs, jacs, ys, ydot, ys, ydot, qdot[:2], 1.0)
    with pytest.raises(ValueError, match="^lambda_:"):
        wl.nominal_references(theta_hat, m34, xs, jacs, ys, ydot, ys, ydot, qdot, "a")
    with pytest.raises(ValueError, match="^q:"):
        wl.pinv(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="singular"):
        wl.pinv(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="^potential:"):
        wl.potential_gradient(theta, 1.0, 1.0, 1.0, 2.0)
    with pytest.raises(ValueError, match="^m:"):
        wl.normalize_m(np.zeros((3, 4)), 1.0)
    out = wl.pinv([[1.0, 0.0], [0.0, 2.0]])
    assert out.dtype == np.float64


def test_controller_class_matches_the_kernels():
    rng = np.random.default_rng(21)
    k, n = 2, 4
    m34, theta, theta_hat, xs, jacs, qdot, ys, ydot = scene(rng, k, n)
    y_d = ys + rng.uniform(-20, 20, (k, 2))
    yd_dot = rng.uniform(-10, 10, (k, 2))
    p0 = abs(wl.singularity_measure(theta_hat))
    ctl = wl.WangLiuKinematics(
        k,
        n,
        m34,
        theta_hat,
        1.5,
        3.0,
        0.0,
        0.7,
        1e3,
        1e-3,
        0.0,
        1.0 / p0**2,
        1.0,
        0.5 * p0,
        0.1 * p0,
    )
    ctl.step(xs, jacs, ys, ydot, qdot, y_d, yd_dot, 1e-3)
    ref = wl.nominal_references(theta_hat, m34, xs, jacs, ys, ydot, y_d, yd_dot, qdot, 1.5)
    np.testing.assert_allclose(ctl.qdot_r, ref["qdot_r"], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ctl.s_q, ref["s_q"], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ctl.h_hat, ref["h_hat"], rtol=1e-12)
    qh = np_q(theta_hat, m34, ys, jacs)
    tau_img = -3.0 * ref["s_q"] - 0.7 * qh.T @ ref["h_hat"]
    np.testing.assert_allclose(ctl.image_torque, tau_img, rtol=1e-9, atol=1e-9)
    f_phi = rng.uniform(-1, 1, n)
    np.testing.assert_allclose(ctl.torque(f_phi), f_phi + tau_img, rtol=1e-9, atol=1e-9)
    # eq. (32), implementable form, against NumPy: -Gamma^-1 (Y(ydot) h_hat + sum W^T B1 e)
    g = np_g(xs, jacs, ys, ydot, qdot)
    y_mat = -0.7 * g.T @ qh @ np.linalg.pinv(qh)
    w_term = sum(
        -np_d(np.append(x, 1.0), y).T @ (1e-3 * (-np_a(theta_hat, m34, y) @ np.append(x, 1.0)))
        for x, y in zip(xs, ys, strict=True)
    )
    rate = -(y_mat @ ref["h_hat"] + w_term) / 1e3
    np.testing.assert_allclose(ctl.theta_rate, rate, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(ctl.theta_hat, theta_hat + 1e-3 * rate, rtol=1e-12)
    with pytest.raises(ValueError, match="^qdot:"):
        ctl.step(xs, jacs, ys, ydot, qdot[:2], y_d, yd_dot, 1e-3)
    with pytest.raises(ValueError, match="^dt:"):
        ctl.step(xs, jacs, ys, ydot, qdot, y_d, yd_dot, 0.0)
    # valid arguments the law cannot continue from (a point the estimate puts behind the
    # camera) are not bad input: ControllerError, a RuntimeError
    th = ctl.theta_hat
    behind = xs.copy()
    behind[0] = -1e3 * th[8:11] / np.dot(th[8:11], th[8:11])
    with pytest.raises(uvs.ControllerError) as err:
        ctl.step(behind, jacs, ys, ydot, qdot, y_d, yd_dot, 1e-3)
    assert isinstance(err.value, RuntimeError) and not isinstance(err.value, ValueError)
    with pytest.raises(ValueError, match="^law:"):
        wl.WangLiuKinematics(
            k, n, m34, theta_hat, 1.5, 3.0, 0.0, 0.7, 1e3, 1e-3, 0.0, 1.0, 1.0, 2.0, 1.0, law="x"
        )
    # the potential's gamma is `gamma_u` here (`gamma` is Γ): the error names the argument
    with pytest.raises(ValueError, match="^gamma_u:"):
        wl.WangLiuKinematics(
            k, n, m34, theta_hat, 1.5, 3.0, 0.0, 0.7, 1e3, 1e-3, 0.0, 1.0, "x", 2.0, 1.0
        )
    with pytest.raises(ValueError, match="^gamma:"):
        wl.WangLiuKinematics(
            k, n, m34, theta_hat, 1.5, 3.0, 0.0, 0.7, "x", 1e-3, 0.0, 1.0, 1.0, 2.0, 1.0
        )


def test_estimator_class_extrapolates_a_ramp():
    # From finite differences the tracker is exact on a ramp from the third sample on; from
    # rest (the default) it starts at zero velocity and locks on within a second (R12).
    for start, frames, atol in (("differences", 10, 1e-6), ("rest", 120, 0.05)):
        est = wl.ImageVelocityEstimator(1, start=start)
        for i in range(frames):
            t = i / 120
            est.update(t, [[100.0 + 30.0 * t, 50.0 - 10.0 * t]])
        te = (frames - 1) / 120 + 0.013
        y, v = est.estimate(te)
        np.testing.assert_allclose(v, [[30.0, -10.0]], atol=atol)
        np.testing.assert_allclose(y, [[100.0 + 30.0 * te, 50.0 - 10.0 * te]], atol=atol)
    est = wl.ImageVelocityEstimator(1)
    est.update(0.0, [[100.0, 50.0]])
    est.update(1 / 120, [[100.25, 50.0]])
    _, v = est.estimate(1 / 120)
    assert 0.0 < v[0, 0] < 0.25 * 120  # a fraction of the two-point difference
    with pytest.raises(ValueError, match="^t:"):
        est.estimate(100.0)
    with pytest.raises(ValueError, match="^start:"):
        wl.ImageVelocityEstimator(1, start="zero")


def test_gamma_from_regressor_scale():
    rng = np.random.default_rng(31)
    m34, theta, theta_hat, xs, jacs, qdot, ys, ydot = scene(rng, 3, 3)
    ref = sum((np_d(np.append(x, 1.0), y) ** 2).sum(axis=0) for x, y in zip(xs, ys, strict=True))
    np.testing.assert_allclose(wl.gamma_from_regressor_scale(xs, ys, 4.0), ref / 4.0, rtol=1e-12)
    with pytest.raises(ValueError, match="^kappa:"):
        wl.gamma_from_regressor_scale(xs, ys, -1.0)
