"""Type stubs of `uvs._core` (hand-written; keep in sync with crates/uvs-py)."""

from typing import Literal

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
F64Array = npt.NDArray[np.float64]
OpticalAxis = Literal["+z", "-z"]

__version__: str

# --- gen3 (crates/uvs-py/src/gen3.rs) ---
GEN3_FIXED_JOINTS: list[float]
GEN3_LINKS: list[float]

def gen3_fk_dh(q7: ArrayLike) -> F64Array: ...
def gen3_fk(theta: ArrayLike) -> F64Array: ...
def gen3_jacobian(theta: ArrayLike) -> F64Array: ...
def gen3_expand(theta: ArrayLike) -> F64Array: ...

# --- leite (crates/uvs-py/src/leite.rs) ---
def leite_a_perp(l: ArrayLike, beta: float, f_alpha: float, phi: float) -> F64Array: ...
def leite_a_z(l: ArrayLike, beta: float) -> F64Array: ...
def leite_j_perp(
    theta: ArrayLike, a_perp: ArrayLike, optical_axis: OpticalAxis = "+z"
) -> F64Array: ...
def leite_j_z(theta: ArrayLike, a_z: ArrayLike, optical_axis: OpticalAxis = "+z") -> F64Array: ...
def leite_y_perp(theta: ArrayLike, u: ArrayLike, optical_axis: OpticalAxis = "+z") -> F64Array: ...
def leite_y_z(theta: ArrayLike, u: ArrayLike, optical_axis: OpticalAxis = "+z") -> F64Array: ...
def leite_y_bar_perp(
    theta: ArrayLike, p_v: ArrayLike, u: ArrayLike, optical_axis: OpticalAxis = "+z"
) -> F64Array: ...
def leite_y_bar_z(
    theta: ArrayLike, p_v: ArrayLike, u: ArrayLike, o_c: ArrayLike, optical_axis: OpticalAxis = "+z"
) -> F64Array: ...
def leite_image_jacobian(
    theta: ArrayLike,
    p_v: ArrayLike,
    a_perp: ArrayLike,
    a_z: ArrayLike,
    o_c: ArrayLike,
    optical_axis: OpticalAxis = "+z",
) -> F64Array: ...
def leite_depth_to_area_beta(f_alpha: float, side: float) -> float: ...

# --- dynamics (crates/uvs-py/src/dynamics.rs) ---
class RobotModel:
    @staticmethod
    def from_urdf_str(
        xml: str,
        tip_link: str,
        base_link: str | None = None,
        active_joints: list[str] | None = None,
        locked: list[tuple[str, float]] | None = None,
    ) -> RobotModel: ...
    @staticmethod
    def from_urdf_file(
        path: str,
        tip_link: str,
        base_link: str | None = None,
        active_joints: list[str] | None = None,
        locked: list[tuple[str, float]] | None = None,
    ) -> RobotModel: ...
    @property
    def dof(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def link_names(self) -> list[str]: ...
    @property
    def base_link(self) -> str: ...
    @property
    def tip_link(self) -> str: ...
    @property
    def locked_joints(self) -> list[tuple[str, float]]: ...
    @property
    def joint_limits(self) -> F64Array: ...
    @property
    def gravity_vector(self) -> F64Array: ...
    def with_gravity(self, g: ArrayLike) -> RobotModel: ...
    def with_parameters(self, params: ArrayLike) -> RobotModel: ...
    def parameters(self) -> F64Array: ...
    def fk(self, q: ArrayLike, link: str) -> F64Array: ...
    def point_jacobian(self, q: ArrayLike, link: str, point: ArrayLike) -> F64Array: ...
    def mass_matrix(self, q: ArrayLike) -> F64Array: ...
    def coriolis_matrix(self, q: ArrayLike, dq: ArrayLike) -> F64Array: ...
    def gravity(self, q: ArrayLike) -> F64Array: ...
    def inverse_dynamics(self, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike) -> F64Array: ...
    def slotine_li(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        dq_r: ArrayLike,
        ddq_r: ArrayLike,
        params: ArrayLike | None = None,
    ) -> F64Array: ...
    def regressor(
        self, q: ArrayLike, dq: ArrayLike, dq_r: ArrayLike, ddq_r: ArrayLike
    ) -> F64Array: ...
    def regressor_transpose_mul(
        self, q: ArrayLike, dq: ArrayLike, dq_r: ArrayLike, ddq_r: ArrayLike, sigma: ArrayLike
    ) -> F64Array: ...
    def forward_dynamics(self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike) -> F64Array: ...

def dyn_params_from_inertial(mass: float, com: ArrayLike, inertia: ArrayLike) -> F64Array: ...
def dyn_inertial_from_params(params: ArrayLike) -> tuple[float, F64Array, F64Array]: ...
def dyn_is_physically_consistent(params: ArrayLike, tol: float = 1e-12) -> bool: ...

# --- wang_liu (crates/uvs-py/src/wang_liu.rs) ---
def wl_bracket_regressor(
    x: ArrayLike, jacobians: ArrayLike, y: ArrayLike, w: ArrayLike, qdot: ArrayLike
) -> F64Array: ...
def wl_combined_q(theta: ArrayLike, m34: float, y: ArrayLike, jacobians: ArrayLike) -> F64Array: ...
def wl_depth(theta: ArrayLike, m34: float, x: ArrayLike) -> float: ...
def wl_gamma_from_regressor_scale(x: ArrayLike, y: ArrayLike, kappa: float) -> F64Array: ...
def wl_interaction_matrix(theta: ArrayLike, m34: float, y: ArrayLike) -> F64Array: ...
def wl_m_from_theta(theta: ArrayLike, m34: float) -> F64Array: ...
def wl_nominal_references(
    theta_hat: ArrayLike,
    m34: float,
    x: ArrayLike,
    jacobians: ArrayLike,
    y: ArrayLike,
    y_dot: ArrayLike,
    y_d: ArrayLike,
    yd_dot: ArrayLike,
    qdot: ArrayLike,
    lambda_: float,
) -> F64Array: ...
def wl_normalize_m(m: ArrayLike, m34: float) -> F64Array: ...
def wl_pinv(q: ArrayLike) -> F64Array: ...
def wl_potential_gradient(
    theta: ArrayLike, eta: float, gamma: float, epsilon: float, phi: float
) -> F64Array: ...
def wl_potential_value(
    theta: ArrayLike, eta: float, gamma: float, epsilon: float, phi: float
) -> float: ...
def wl_project(theta: ArrayLike, m34: float, x: ArrayLike) -> F64Array: ...
def wl_projection_error(
    theta_hat: ArrayLike, m34: float, x: ArrayLike, y: ArrayLike
) -> F64Array: ...
def wl_regressor_d(rho: ArrayLike, y: ArrayLike) -> F64Array: ...
def wl_regressor_l(
    theta_hat: ArrayLike,
    m34: float,
    x: ArrayLike,
    jacobians: ArrayLike,
    y: ArrayLike,
    s_y: ArrayLike,
    k3: float,
) -> F64Array: ...
def wl_regressor_w(x: ArrayLike, y: ArrayLike) -> F64Array: ...
def wl_regressor_y(
    theta_hat: ArrayLike,
    m34: float,
    x: ArrayLike,
    jacobians: ArrayLike,
    y: ArrayLike,
    w: ArrayLike,
    qdot: ArrayLike,
    k3: float,
) -> F64Array: ...
def wl_singularity_measure(theta: ArrayLike) -> float: ...
def wl_theta_from_m(m: ArrayLike) -> F64Array: ...

class ImageVelocityEstimator:
    def __init__(
        self, k: int, xi: float = 0.6, max_gap: float = 0.25, max_extrapolation: float = 0.25
    ) -> None: ...
    def update(self, t: ArrayLike, y: ArrayLike) -> object: ...
    def estimate(self, t: ArrayLike) -> object: ...

class WangLiuController:
    def __init__(
        self,
        k: int,
        n: int,
        m34: float,
        theta0: ArrayLike,
        lambda_: float,
        k1: float,
        k2: float,
        k3: float,
        gamma: float,
        b1: float,
        b2: float,
        eta: float,
        gamma_u: float,
        epsilon: float,
        phi: float,
        qddot_r_tau: float = 0.005,
        law: str = "implementable",
        damping_band: float = 0.001,
        singular_tol: float = 1e-07,
    ) -> None: ...
    def step(
        self,
        x: ArrayLike,
        jacobians: ArrayLike,
        y: ArrayLike,
        y_dot: ArrayLike,
        qdot: ArrayLike,
        y_d: ArrayLike,
        yd_dot: ArrayLike,
        dt: ArrayLike,
    ) -> object: ...
    def torque(self, f_phi: ArrayLike) -> object: ...
    def set_theta_hat(self, theta: ArrayLike) -> object: ...
    @property
    def qddot_r(self) -> object: ...
    @property
    def theta_rate(self) -> object: ...
    @property
    def s_q(self) -> object: ...
    @property
    def pinv_state(self) -> object: ...
    @property
    def image_torque(self) -> object: ...
    @property
    def h_hat(self) -> object: ...
    @property
    def depths(self) -> object: ...
    @property
    def projection_errors(self) -> object: ...
    @property
    def image_errors(self) -> object: ...
    @property
    def qdot_r(self) -> object: ...
    @property
    def theta_hat(self) -> object: ...
    @property
    def potential_state(self) -> object: ...

# --- sim (crates/uvs-py/src/sim.rs) ---
def sim_scenario_normalize(json: str) -> str: ...
def sim_scenario_to_toml(json: str) -> str: ...
def sim_scenario_from_toml(text: str) -> str: ...
def sim_run(
    scenario_json: str, urdf: str, duration: float | None = None
) -> tuple[dict[str, F64Array], dict[str, float | int | bool]]: ...

class SimController:
    def __init__(self, scenario_json: str, urdf: str) -> None: ...
    def step(
        self, t: float, q: ArrayLike, dq: ArrayLike, frame: tuple[float, ArrayLike] | None = None
    ) -> F64Array: ...
    @property
    def kind(self) -> str: ...
    @property
    def points(self) -> int: ...
    @property
    def dt(self) -> float: ...
    def camera(self) -> tuple[F64Array, F64Array, F64Array, F64Array]: ...
    def state(self) -> dict[str, object]: ...

# --- identify (crates/uvs-py/src/identify.rs) ---
def identify_log(
    robot: RobotModel,
    t: ArrayLike,
    q: ArrayLike,
    dq: ArrayLike,
    tau: ArrayLike,
    friction: str = "viscous",
    cutoff_hz: float | None = None,
    stride: int = 1,
    holdout: float = 0.0,
    weighting: str | ArrayLike | None = None,
    ridge: float = 0.0,
    base_samples: int = 400,
    seed: int = 1,
) -> dict: ...
def identify_predict(
    robot: RobotModel,
    t: ArrayLike,
    q: ArrayLike,
    dq: ArrayLike,
    tau: ArrayLike,
    params: ArrayLike,
    friction: str = "viscous",
    cutoff_hz: float | None = None,
    stride: int = 1,
    holdout: float = 0.0,
    base_samples: int = 400,
    seed: int = 1,
) -> tuple[F64Array, F64Array, F64Array, float]: ...
def identify_base_parameters(
    robot: RobotModel, friction: str = "viscous", samples: int = 400, seed: int = 1
) -> dict: ...
def identify_design_excitation(
    robot: RobotModel,
    q0: ArrayLike,
    period_s: float = 10.0,
    harmonics: int = 5,
    samples: int = 100,
    iterations: int = 300,
    seed: int = 7,
    friction: str = "viscous",
    margin: float = 0.1,
    velocity_fraction: float = 0.5,
    acceleration: float = 3.0,
    torque_fraction: float = 0.8,
) -> dict: ...
def identify_fourier_eval(
    period_s: float, q0: ArrayLike, a: ArrayLike, b: ArrayLike, t: ArrayLike
) -> tuple[F64Array, F64Array, F64Array]: ...
def identify_run_excitation(
    plant: RobotModel,
    nominal: RobotModel,
    period_s: float,
    q0: ArrayLike,
    a: ArrayLike,
    b: ArrayLike,
    duration: float = 20.0,
    dt: float = 1e-3,
    damping: float = 0.0,
    kp: float = 100.0,
    kd: float = 20.0,
) -> dict[str, F64Array]: ...
def identify_run_adaptive(
    scenario_json: str, urdf: str, duration: float | None = None, phi_every: int = 100
) -> dict[str, F64Array]: ...
