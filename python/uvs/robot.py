"""Rigid-body dynamics of a robot arm from its URDF (``uvs.Robot``), computed in Rust.

``Robot.from_urdf(path, tip_link=...)`` builds the serial chain from the URDF's root link (or
``base_link``) to ``tip_link``; ``active_joints`` choose the joints that move (default: every
movable joint of the chain that is not locked) and ``locked`` holds the others at given values
(their links merge into composite bodies). Joint vectors are in the chain order of
:attr:`Robot.joint_names`. Every method takes float64 arrays (lists accepted), returns float64
NumPy arrays, and raises ``ValueError`` naming the argument on bad input.

Inertial parameters: 10 per moving body, ``[m, m·c_x, m·c_y, m·c_z, I_xx, I_xy, I_xz, I_yy, I_yz,
I_zz]`` about the body frame origin (the frame of the body's active joint), stacked base to tip.
The Slotine–Li regressor satisfies ``regressor(q, dq, dq_r, ddq_r) @ π == M(q) ddq_r +
C(q, dq) dq_r + g(q)`` with the Christoffel-consistent C (``Ṁ − 2C`` skew-symmetric), the ``Y_d``
of Leite–Lizarralde Table 1 and the ``F`` of Wang & Liu eqs. (10), (33)–(34).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np

from uvs import _core

__all__ = [
    "Robot",
    "params_from_inertial",
    "inertial_from_params",
    "is_physically_consistent",
]


def _flag(check_inertia) -> bool:
    if not isinstance(check_inertia, bool):
        raise ValueError(f"check_inertia: expected True or False, got {check_inertia!r}")
    return check_inertia


class Robot:
    """The dynamic model of a serial chain read from a URDF (a Rust ``Model`` plus workspace)."""

    def __init__(self, native: _core.RobotModel):
        if not isinstance(native, _core.RobotModel):
            raise ValueError("native: expected a uvs._core.RobotModel (use Robot.from_urdf)")
        self._m = native

    @classmethod
    def from_urdf(
        cls,
        path: str | os.PathLike,
        *,
        tip_link: str,
        active_joints: Sequence[str] | None = None,
        locked: Mapping[str, float] | None = None,
        base_link: str | None = None,
        check_inertia: bool = True,
    ) -> Robot:
        """Builds the chain ``base_link`` (default: the URDF's root) → ``tip_link`` of a URDF file.

        ``active_joints``: revolute/continuous joints of the chain, base to tip. ``locked``: joint
        name → value for every other movable joint of the chain (and any movable joint branching
        off it). Raises ``ValueError`` for unknown links or joints, a document that is not a
        serial chain, non-finite numbers anywhere (origins, axes, limits, inertials, locked
        values), a negative mass, or — unless ``check_inertia=False`` — inertial parameters no
        rigid body has (inertia without mass, an inertia about the centre of mass that is not
        positive semi-definite or breaks the triangle inequalities). Errors name the link or joint.
        """
        if active_joints is not None:
            if isinstance(active_joints, str):
                raise ValueError("active_joints: expected a sequence of joint names, not a string")
            active_joints = [str(j) for j in active_joints]
        locked_list = None
        if locked is not None:
            if not isinstance(locked, Mapping):
                raise ValueError("locked: expected a mapping joint name -> value")
            locked_list = []
            for name, value in locked.items():
                try:
                    v = float(value)
                except (TypeError, ValueError) as exc:
                    raise ValueError(f"locked: the value of {name!r} is not a real number") from exc
                locked_list.append((str(name), v))
        native = _core.RobotModel.from_urdf_file(
            os.fspath(path), tip_link, base_link, active_joints, locked_list, _flag(check_inertia)
        )
        return cls(native)

    @classmethod
    def from_urdf_string(
        cls,
        xml: str,
        *,
        tip_link: str,
        active_joints: Sequence[str] | None = None,
        locked: Mapping[str, float] | None = None,
        base_link: str | None = None,
        check_inertia: bool = True,
    ) -> Robot:
        """As :meth:`from_urdf`, from URDF text."""
        locked_list = None if locked is None else [(str(k), float(v)) for k, v in locked.items()]
        act = None if active_joints is None else [str(j) for j in active_joints]
        return cls(
            _core.RobotModel.from_urdf_str(
                xml, tip_link, base_link, act, locked_list, _flag(check_inertia)
            )
        )

    # --- description -------------------------------------------------------------------------

    @property
    def dof(self) -> int:
        """Number of active joints."""
        return self._m.dof

    @property
    def joint_names(self) -> list[str]:
        """Active joints in chain order (the order of every joint vector)."""
        return self._m.joint_names

    @property
    def link_names(self) -> list[str]:
        """Every link of the model (accepted by :meth:`fk` and :meth:`point_jacobian`)."""
        return self._m.link_names

    @property
    def base_link(self) -> str:
        return self._m.base_link

    @property
    def tip_link(self) -> str:
        return self._m.tip_link

    @property
    def locked_joints(self) -> dict[str, float]:
        return dict(self._m.locked_joints)

    @property
    def joint_limits(self) -> np.ndarray:
        """(dof, 4) array of (lower, upper, effort, velocity) from the URDF (±inf: continuous)."""
        return self._m.joint_limits

    @property
    def gravity_vector(self) -> np.ndarray:
        """Gravity in the base frame (default (0, 0, −9.81) m/s²)."""
        return self._m.gravity_vector

    def with_gravity(self, g) -> Robot:
        """A copy with another gravity vector (base frame, m/s²)."""
        return Robot(self._m.with_gravity(g))

    def with_parameters(self, params) -> Robot:
        """A copy with other inertial parameters (10 per body, see the module docs)."""
        return Robot(self._m.with_parameters(params))

    def parameters(self) -> np.ndarray:
        """The inertial parameters π read from the URDF (10 per moving body, composites merged)."""
        return self._m.parameters()

    # --- kinematics --------------------------------------------------------------------------

    def fk(self, q, link: str) -> np.ndarray:
        """4×4 homogeneous pose of ``link`` in the base frame."""
        return self._m.fk(q, link)

    def point_jacobian(self, q, link: str, point=(0.0, 0.0, 0.0)) -> np.ndarray:
        """3×dof Jacobian, in the base frame, of ``point`` (given in ``link``'s frame)."""
        return self._m.point_jacobian(q, link, point)

    # --- dynamics ----------------------------------------------------------------------------

    def mass_matrix(self, q, out=None) -> np.ndarray:
        """M(q) (composite-rigid-body algorithm).

        Every dynamics call takes an optional ``out``: a C-contiguous float64 array of the
        result's shape that receives the result (and is returned), for loops that call at a
        high rate without allocating."""
        return self._m.mass_matrix(q, out)

    def coriolis_matrix(self, q, dq, out=None) -> np.ndarray:
        """The Christoffel-consistent C(q, q̇): ``Ṁ − 2C`` is skew-symmetric."""
        return self._m.coriolis_matrix(q, dq, out)

    def gravity(self, q, out=None) -> np.ndarray:
        """g(q)."""
        return self._m.gravity(q, out)

    def inverse_dynamics(self, q, dq, ddq, out=None) -> np.ndarray:
        """τ = M(q) q̈ + C(q, q̇) q̇ + g(q) (recursive Newton–Euler)."""
        return self._m.inverse_dynamics(q, dq, ddq, out)

    def slotine_li(self, q, dq, dq_r, ddq_r, params=None) -> np.ndarray:
        """τ = M(q) q̈_r + C(q, q̇) q̇_r + g(q) for ``params`` (default: the URDF's), in one pass."""
        return self._m.slotine_li(q, dq, dq_r, ddq_r, params)

    def regressor(self, q, dq, dq_r, ddq_r, out=None) -> np.ndarray:
        """Y(q, q̇, q̇_r, q̈_r), dof × 10·dof, with ``Y @ π == slotine_li(q, dq, dq_r, ddq_r, π)``."""
        return self._m.regressor(q, dq, dq_r, ddq_r, out)

    def regressor_transpose_mul(self, q, dq, dq_r, ddq_r, sigma) -> np.ndarray:
        """Yᵀσ (length 10·dof) without forming Y, for adaptation laws."""
        return self._m.regressor_transpose_mul(q, dq, dq_r, ddq_r, sigma)

    def forward_dynamics(self, q, dq, tau, out=None) -> np.ndarray:
        """q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − g(q))."""
        return self._m.forward_dynamics(q, dq, tau, out)

    def __repr__(self) -> str:
        return (
            f"Robot(dof={self.dof}, base_link={self.base_link!r}, tip_link={self.tip_link!r}, "
            f"joints={self.joint_names})"
        )


def params_from_inertial(mass, com, inertia) -> np.ndarray:
    """10 inertial parameters from mass, centre of mass (3,) and inertia about the CoM (3, 3)."""
    return _core.dyn_params_from_inertial(mass, com, inertia)


def inertial_from_params(params) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, centre of mass, inertia about the CoM) from 10 inertial parameters."""
    return _core.dyn_inertial_from_params(params)


def is_physically_consistent(params, tol: float = 1e-12) -> bool:
    """True iff the 10 parameters describe a real rigid body (pseudo-inertia positive definite)."""
    return _core.dyn_is_physically_consistent(params, tol)
