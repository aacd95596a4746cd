"""uvs.Robot: cross-check against PyBullet (an independent engine), against uvs.gen3 (the seed's
Table 2 model), the Slotine–Li identities from Python, and ValueError on bad input."""

from __future__ import annotations

import numpy as np
import pytest

import uvs
from uvs import robots
from uvs.robot import inertial_from_params, is_physically_consistent, params_from_inertial

RNG = np.random.default_rng(7)


def gen3(variant="kinova", reduced=False):
    return robots.gen3_robot(variant, reduced=reduced)


def state(n, rng=RNG):
    return rng.uniform(-np.pi, np.pi, n), rng.uniform(-2, 2, n), rng.uniform(-3, 3, n)


@pytest.fixture(scope="module")
def pb():
    # a hard import: the cross-check is an acceptance test and must not skip silently
    import pybullet

    cid = pybullet.connect(pybullet.DIRECT)
    pybullet.setGravity(0, 0, -9.81, physicsClientId=cid)
    yield pybullet, cid
    pybullet.disconnect(cid)


def load(pb, path):
    p, cid = pb
    body = p.loadURDF(
        path, useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid
    )
    for i in range(-1, p.getNumJoints(body, physicsClientId=cid)):
        p.changeDynamics(
            body, i, linearDamping=0, angularDamping=0, jointDamping=0, physicsClientId=cid
        )
    names = [
        p.getJointInfo(body, i, physicsClientId=cid)[12].decode()
        for i in range(p.getNumJoints(body, physicsClientId=cid))
    ]
    moving = [
        i
        for i in range(p.getNumJoints(body, physicsClientId=cid))
        if p.getJointInfo(body, i, physicsClientId=cid)[2] != p.JOINT_FIXED
    ]
    return body, names, moving


@pytest.mark.parametrize("variant,reduced", [("kinova", False), ("seed", False), ("kinova", True)])
def test_matches_pybullet(pb, variant, reduced):
    p, cid = pb
    path = robots.gen3_urdf(variant, locked=robots.GEN3_LOCKED if reduced else None)
    body, names, moving = load(pb, path)
    robot = gen3(variant, reduced)
    n = robot.dof
    assert len(moving) == n
    target = names.index("target_link")
    rng = np.random.default_rng(100 + n)
    for _ in range(100 if not reduced else 30):
        q, dq, ddq = state(n, rng)
        m_pb = np.array(p.calculateMassMatrix(body, list(q), physicsClientId=cid))
        np.testing.assert_allclose(robot.mass_matrix(q), m_pb, rtol=1e-6, atol=1e-9)
        tau_pb = p.calculateInverseDynamics(body, list(q), list(dq), list(ddq), physicsClientId=cid)
        np.testing.assert_allclose(robot.inverse_dynamics(q, dq, ddq), tau_pb, rtol=1e-6, atol=1e-8)
        for k, j in enumerate(moving):
            p.resetJointState(body, j, q[k], physicsClientId=cid)
        st = p.getLinkState(body, target, computeForwardKinematics=True, physicsClientId=cid)
        t = robot.fk(q, "target_link")
        # PyBullet reports link states in single precision
        np.testing.assert_allclose(t[:3, 3], st[4], atol=1e-6)
        rot = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
        np.testing.assert_allclose(t[:3, :3], rot, atol=1e-6)


def _pitch(robot, q, theta1):
    """φ with R_target = Rz(−θ1)·Ry(φ)·R_target(0) (the seed's end-effector pitch)."""
    r0 = robot.fk(np.zeros(robot.dof), "target_link")[:3, :3]
    r = robot.fk(q, "target_link")[:3, :3]
    c, s = np.cos(theta1), np.sin(theta1)
    m = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ r @ r0.T
    return np.arctan2(m[0, 2], m[0, 0])


def test_seed_variant_reduced_reproduces_uvs_gen3():
    from uvs import gen3 as gen3_mod

    robot = gen3("seed", reduced=True)
    assert robot.joint_names == list(robots.GEN3_ACTIVE)
    flip = np.diag([1.0, 1.0, -1.0, -1.0])  # dq/dθ of seed_to_urdf
    for _ in range(50):
        theta = RNG.uniform(-2.2, 2.2, 4)
        q = robots.seed_to_urdf(theta)
        ref = gen3_mod.fk(theta)
        np.testing.assert_allclose(robot.fk(q, "target_link")[:3, 3], ref[:3], atol=1e-12)
        dphi = np.angle(np.exp(1j * (_pitch(robot, q, theta[0]) - ref[3])))
        assert abs(dphi) < 1e-12
        jac = gen3_mod.jacobian(theta)
        np.testing.assert_allclose(
            robot.point_jacobian(q, "target_link") @ flip, jac[:3], atol=1e-12
        )
        h = 1e-6
        row = [
            np.angle(
                np.exp(
                    1j
                    * (
                        _pitch(robot, robots.seed_to_urdf(theta + h * e), theta[0] + h * e[0])
                        - _pitch(robot, robots.seed_to_urdf(theta - h * e), theta[0] - h * e[0])
                    )
                )
            )
            / (2 * h)
            for e in np.eye(4)
        ]
        np.testing.assert_allclose(row, jac[3], atol=1e-7)


def test_slotine_li_identities_from_python():
    for robot in (gen3(), gen3(reduced=True)):
        n = robot.dof
        for _ in range(10):
            q, dq, ddq = state(n)
            dq_r, ddq_r = RNG.normal(size=n), RNG.normal(size=n)
            pi = robot.parameters()
            y = robot.regressor(q, dq, dq_r, ddq_r)
            assert y.shape == (n, 10 * n) and y.dtype == np.float64
            lhs = (
                robot.mass_matrix(q) @ ddq_r
                + robot.coriolis_matrix(q, dq) @ dq_r
                + robot.gravity(q)
            )
            np.testing.assert_allclose(y @ pi, lhs, rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(robot.slotine_li(q, dq, dq_r, ddq_r), lhs, atol=1e-10)
            np.testing.assert_allclose(
                robot.regressor(q, dq, dq, ddq) @ pi,
                robot.inverse_dynamics(q, dq, ddq),
                atol=1e-10,
            )
            sigma = RNG.normal(size=n)
            np.testing.assert_allclose(
                robot.regressor_transpose_mul(q, dq, dq_r, ddq_r, sigma), y.T @ sigma, atol=1e-11
            )
            # Ṁ − 2C skew-symmetric (Ṁ by central differences along q̇)
            h = 1e-6
            mdot = (robot.mass_matrix(q + h * dq) - robot.mass_matrix(q - h * dq)) / (2 * h)
            s = mdot - 2 * robot.coriolis_matrix(q, dq)
            np.testing.assert_allclose(s + s.T, 0, atol=1e-7)
            np.testing.assert_array_equal(robot.coriolis_matrix(q, np.zeros(n)), 0)
            tau = robot.inverse_dynamics(q, dq, ddq)
            np.testing.assert_allclose(robot.forward_dynamics(q, dq, tau), ddq, atol=1e-8)
            # random physically consistent parameters
            p2 = np.concatenate([random_body(RNG) for _ in range(n)])
            np.testing.assert_allclose(
                robot.slotine_li(q, dq, dq_r, ddq_r, p2),
                y @ p2,
                atol=1e-10,
            )
            other = robot.with_parameters(p2)
            np.testing.assert_allclose(
                other.inverse_dynamics(q, dq, ddq), robot.regressor(q, dq, dq, ddq) @ p2, atol=1e-10
            )


def random_body(rng):
    m = rng.uniform(0.2, 3)
    a = rng.normal(size=(3, 3))
    sigma = a @ a.T * 1e-3 * m
    ic = np.trace(sigma) * np.eye(3) - sigma
    return params_from_inertial(m, rng.uniform(-0.1, 0.1, 3), ic)


def test_parameters_are_the_merged_urdf_inertials():
    """Body 7 of the 7-DoF model = bracelet + target plate, merged in numpy from the URDF text."""
    from uvs.robots import gen3_params as P
    from uvs.robots import generate

    robot = gen3()
    pi = robot.parameters()
    assert pi.shape == (70,)
    for b in range(7):
        assert is_physically_consistent(pi[10 * b : 10 * b + 10])
    m_b, c_b, i_b = P.INERTIALS["bracelet_link"]
    m_t, c_t, i_t = generate.target_inertial(P.TARGET_OFFSET_KINOVA)

    def full(i):
        xx, xy, xz, yy, yz, zz = i
        return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])

    # target_link frame in bracelet frame: Tz(-0.061525) Rx(pi) Tz(0.1926)
    rx = np.diag([1.0, -1.0, -1.0])
    p_t = np.array([0, 0, -0.061525]) + rx @ np.array([0, 0, P.TARGET_OFFSET_KINOVA])
    c_t_b = rx @ np.array(c_t) + p_t
    m = m_b + m_t
    com = (m_b * np.array(c_b) + m_t * c_t_b) / m

    def shift(mass, c, ic):
        return ic + mass * (np.dot(c, c) * np.eye(3) - np.outer(c, c))

    io = shift(m_b, np.array(c_b), full(i_b)) + shift(m_t, c_t_b, rx @ full(i_t) @ rx.T)
    mass, c, ic = inertial_from_params(pi[60:70])
    assert mass == pytest.approx(m, abs=1e-12)
    np.testing.assert_allclose(c, com, atol=1e-12)
    np.testing.assert_allclose(
        ic + mass * (np.dot(c, c) * np.eye(3) - np.outer(c, c)), io, atol=1e-12
    )


def test_inertial_helpers():
    ic = np.array([[0.02, 0.001, 0], [0.001, 0.03, 0.002], [0, 0.002, 0.025]])
    p = params_from_inertial(1.5, [0.1, -0.2, 0.05], ic)
    m, c, i2 = inertial_from_params(p)
    assert m == 1.5
    np.testing.assert_allclose(c, [0.1, -0.2, 0.05], atol=1e-15)
    np.testing.assert_allclose(i2, ic, atol=1e-15)
    assert is_physically_consistent(p)
    assert not is_physically_consistent(params_from_inertial(1.0, [0, 0, 0], np.diag([1, 1, 3.0])))
    with pytest.raises(ValueError, match="mass"):
        params_from_inertial(-1.0, [0, 0, 0], np.eye(3))
    with pytest.raises(ValueError, match="inertia"):
        params_from_inertial(1.0, [0, 0, 0], [[1, 2, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(ValueError, match="params"):
        inertial_from_params(np.ones(9))


def test_description():
    robot = gen3(reduced=True)
    assert robot.dof == 4
    assert robot.locked_joints == robots.GEN3_LOCKED
    assert "target_link" in robot.link_names and robot.base_link == "base_link"
    lim = robot.joint_limits
    assert lim.shape == (4, 4) and np.isinf(lim[0, 1]) and lim[1, 1] == 2.41
    np.testing.assert_array_equal(robot.gravity_vector, [0, 0, -9.81])
    q = RNG.normal(size=4)
    np.testing.assert_allclose(robot.with_gravity([0, 0, 0]).gravity(q), 0)
    np.testing.assert_allclose(robot.with_gravity([0, 0, -19.62]).gravity(q), 2 * robot.gravity(q))
    # lists are accepted, outputs are float64 arrays
    out = robot.inverse_dynamics([0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0])
    assert isinstance(out, np.ndarray) and out.dtype == np.float64


def test_bad_input_raises_value_error(tmp_path):
    path = robots.gen3_urdf()
    robot = gen3()
    z = np.zeros(7)
    cases = [
        (lambda: robot.mass_matrix(np.zeros(6)), "q"),
        (lambda: robot.inverse_dynamics(z, [np.nan] * 7, z), "dq"),
        (lambda: robot.fk(z, "nope_link"), "nope_link"),
        (lambda: robot.point_jacobian(z, "target_link", [0, 0]), "point"),
        (lambda: robot.slotine_li(z, z, z, z, np.ones(69)), "params"),
        (lambda: robot.regressor(z, z, z, "abc"), "ddq_r"),
        (lambda: robot.regressor(z, z, [np.nan] * 7, z), "dq_r"),
        (lambda: robot.regressor(z, np.zeros(6), z, z), "dq"),
        (lambda: robot.regressor(z, [np.inf] * 7, [np.inf] * 7, z), "dq"),
        (lambda: robot.forward_dynamics(z, z, [np.inf] * 7), "tau"),
        (lambda: robot.with_parameters(np.ones(3)), "params"),
        (lambda: uvs.Robot.from_urdf(path, tip_link="nope_link"), "nope_link"),
        (lambda: uvs.Robot.from_urdf(path, tip_link="target_link", active_joints=["j9"]), "j9"),
        (
            lambda: uvs.Robot.from_urdf(
                path, tip_link="target_link", locked={"joint_3": float("nan")}
            ),
            "joint_3",
        ),
        (
            lambda: uvs.Robot.from_urdf(path, tip_link="target_link", active_joints=["joint_1"]),
            "neither active nor locked",
        ),
        (lambda: uvs.Robot.from_urdf(tmp_path / "missing.urdf", tip_link="x"), "missing"),
    ]
    for fn, msg in cases:
        with pytest.raises(ValueError, match=msg):
            fn()
    branch = tmp_path / "branch.urdf"
    branch.write_text(
        open(path)
        .read()
        .replace(
            "</robot>",
            '<link name="finger"/><joint name="finger_joint" type="continuous">'
            '<parent link="forearm_link"/><child link="finger"/><axis xyz="1 0 0"/></joint>'
            "</robot>",
        )
    )
    with pytest.raises(ValueError, match="not a serial chain"):
        uvs.Robot.from_urdf(branch, tip_link="target_link")
    assert (
        uvs.Robot.from_urdf(branch, tip_link="target_link", locked={"finger_joint": 0.1}).dof == 7
    )


def test_out_arrays_receive_the_result_and_bad_ones_are_refused():
    r = gen3()
    n = r.dof
    q, dq, ddq = state(n)
    calls = {
        "mass_matrix": ((q,), (n, n)),
        "coriolis_matrix": ((q, dq), (n, n)),
        "gravity": ((q,), (n,)),
        "inverse_dynamics": ((q, dq, ddq), (n,)),
        "regressor": ((q, dq, dq, ddq), (n, 10 * n)),
        "forward_dynamics": ((q, dq, ddq), (n,)),
    }
    for name, (args, shape) in calls.items():
        f = getattr(r, name)
        want = f(*args)
        out = np.full(shape, np.nan)
        got = f(*args, out=out)
        assert got is out, name
        np.testing.assert_array_equal(out, want, err_msg=name)
        # lists convert the same way as arrays
        np.testing.assert_array_equal(f(*[list(a) for a in args]), want, err_msg=name)
        for bad in (
            np.zeros(shape[::-1] if len(shape) == 2 else (n + 1,)),
            np.zeros(shape, np.float32),
        ):
            if bad.shape == shape and bad.dtype == np.float64:
                continue
            with pytest.raises(ValueError, match="out"):
                f(*args, out=bad)
        ro = np.zeros(shape)
        ro.flags.writeable = False
        with pytest.raises(ValueError, match="out"):
            f(*args, out=ro)
    # the fast path still checks lengths and finiteness, naming the argument
    with pytest.raises(ValueError, match="dq: expected length"):
        r.inverse_dynamics(q, dq[:-1], ddq)
    bad = dq.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="dq: contains a non-finite"):
        r.coriolis_matrix(q, bad)
    # a non-contiguous view takes the general path and gives the same result
    qq = np.repeat(q, 2)[::2]
    np.testing.assert_array_equal(r.gravity(qq), r.gravity(q))


def test_regressor_with_dq_passed_twice_equals_two_copies():
    """`regressor(q, dq, dq, ddq)` converts the shared array once (issue 13): the same Y as
    with a copy, and Y(q, q̇, q̇_r, q̈_r) still tells q̇ from q̇_r when they differ."""
    robot = gen3()
    rng = np.random.default_rng(3)
    q, dq, dq_r, ddq = (rng.uniform(-1, 1, 7) for _ in range(4))
    same = robot.regressor(q, dq, dq, ddq)
    np.testing.assert_array_equal(same, robot.regressor(q, dq, dq.copy(), ddq))
    mixed = robot.regressor(q, dq, dq_r, ddq)
    assert np.abs(mixed - same).max() > 1e-3
    np.testing.assert_array_equal(mixed, robot.regressor(q, dq.copy(), dq_r.copy(), ddq))
