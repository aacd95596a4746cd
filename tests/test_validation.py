"""Input validation (issue 12): non-physical or non-finite URDFs are rejected naming the link or
joint (with an explicit opt-out for the inertia check), argument errors name the argument, and
non-finite results from finite inputs are errors."""

from __future__ import annotations

import numpy as np
import pytest

import uvs
from uvs.robot import is_physically_consistent
from uvs.robots import gen3_robot

ORIGIN = 'xyz="0 0 0.1" rpy="0 0 0"'


def urdf(mass="1.0", ixx="0.01", iyy="0.02", izz="0.025", origin=ORIGIN, com="0.1 0 0"):
    return f"""<robot name="t">
  <link name="base"/>
  <link name="arm">
    <inertial><origin xyz="{com}" rpy="0 0 0"/><mass value="{mass}"/>
      <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm"/><origin {origin}/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
</robot>"""


def load(xml, **kw):
    return uvs.Robot.from_urdf_string(xml, tip_link="arm", **kw)


def test_a_physical_urdf_loads():
    r = load(urdf())
    assert r.dof == 1 and np.all(np.isfinite(r.gravity([0.3])))


@pytest.mark.parametrize(
    "kw, what",
    [
        ({"ixx": "-0.01"}, "positive semi-definite"),
        ({"izz": "0.05", "ixx": "0.01", "iyy": "0.01"}, "triangle inequality"),
        ({"mass": "0"}, "without mass"),
    ],
)
def test_non_physical_inertia_is_rejected_unless_opted_out(kw, what, tmp_path):
    xml = urdf(**kw)
    with pytest.raises(ValueError, match=rf"link 'arm'.*{what}.*check_inertia"):
        load(xml)
    f = tmp_path / "bad.urdf"
    f.write_text(xml)
    with pytest.raises(ValueError, match="link 'arm'"):
        uvs.Robot.from_urdf(f, tip_link="arm")
    r = load(xml, check_inertia=False)  # the user who knows better
    assert r.dof == 1
    assert uvs.Robot.from_urdf(f, tip_link="arm", check_inertia=False).dof == 1


def test_negative_mass_and_non_finite_numbers_are_always_rejected():
    for check in (True, False):
        with pytest.raises(ValueError, match="link 'arm': negative mass"):
            load(urdf(mass="-2"), check_inertia=check)
        with pytest.raises(ValueError, match="joint 'j1': the origin.*non-finite"):
            load(urdf(origin='xyz="0 nan 0.1" rpy="0 0 0"'), check_inertia=check)
        with pytest.raises(ValueError, match="link 'arm'.*non-finite"):
            load(urdf(ixx="inf"), check_inertia=check)
        with pytest.raises(ValueError, match="link 'arm': the inertial origin.*non-finite"):
            load(urdf(com="NaN 0 0"), check_inertia=check)
    with pytest.raises(ValueError, match="check_inertia"):
        load(urdf(), check_inertia="no")


def test_argument_errors_name_the_argument():
    r = gen3_robot()
    with pytest.raises(ValueError, match=r"^g: "):
        r.with_gravity([0.0, np.nan, -9.81])
    with pytest.raises(ValueError, match=r"^g: "):
        r.with_gravity([0.0, -9.81])
    p = r.parameters()[:10]
    with pytest.raises(ValueError, match="tol"):
        is_physically_consistent(p, tol=float("nan"))
    with pytest.raises(ValueError, match="tol"):
        is_physically_consistent(p, tol=-1.0)
    assert is_physically_consistent(p)


def test_the_argument_convention_of_the_bindings():
    """Arguments convert through `crate::convert` (`#[pyo3(from_py_with = arg::NAME)]`): every
    conversion error is a ValueError whose message starts with the argument's name. PyO3 itself
    names the argument only in a TypeError ("argument 'k': ..."), and passes a ValueError raised
    by a plain `FromPyObject` argument on without the name, which is why the names are explicit."""
    from uvs._core import testing

    np.testing.assert_array_equal(testing.echo_vector([1.0, 2]), [1.0, 2.0])
    np.testing.assert_array_equal(testing.echo_vector(np.arange(20.0)), np.arange(20.0))
    for bad, what in [
        ([0.0, np.nan], "non-finite"),
        ("abc", "real numbers"),
        (np.zeros((2, 2)), "1-D"),
        ([1.0, "x"], "real numbers"),
    ]:
        with pytest.raises(ValueError, match=rf"^q: .*{what}"):
            testing.echo_vector(bad)
    with pytest.raises(ValueError) as err:
        testing.echo_vector_unnamed([np.nan])
    assert str(err.value) == "contains a non-finite value"
    # a parameter PyO3 converts (an int here) keeps PyO3's TypeError naming the argument
    with pytest.raises(TypeError, match="argument 'k'"):
        uvs.wang_liu.ImageVelocityEstimator("two")


def test_non_finite_results_from_finite_inputs_are_errors():
    r = gen3_robot(reduced=True)
    q, z = np.zeros(4), np.zeros(4)
    big = np.full(4, 1e300)
    cases = [
        ("inverse_dynamics", lambda: r.inverse_dynamics(q, big, z)),
        ("slotine_li", lambda: r.slotine_li(q, big, big, z)),
        ("regressor", lambda: r.regressor(q, big, big, z)),
        ("regressor_transpose_mul", lambda: r.regressor_transpose_mul(q, big, big, z, big)),
        ("forward_dynamics", lambda: r.forward_dynamics(q, big, z)),
        ("inverse_dynamics", lambda: r.inverse_dynamics(q, z, np.full(4, 1e308))),
    ]
    for name, call in cases:
        with pytest.raises(ValueError, match=rf"^{name}: the result is not finite"):
            call()
    # ordinary inputs still work
    assert np.all(np.isfinite(r.inverse_dynamics(q, np.ones(4), np.ones(4))))
