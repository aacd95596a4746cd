//! Joint-space trajectory tracking by computed torque on the nominal model: the law that runs
//! an exciting trajectory (`[trajectory] kind = "excitation"`) so that a user can identify the
//! dynamic parameters before servoing (docs/identification.md). No vision.
//!
//! The control law (Spong, Hutchinson & Vidyasagar, *Robot Modeling and Control*, 2006, §8.3,
//! "inverse dynamics"; Khalil & Dombre 2002, §14.4 "computed torque"):
//!
//! ```text
//! v = q̈_d + K_d (q̇_d − q̇) + K_p (q_d − q)                 (commanded_acceleration)
//! τ = sat(M̂(q) v + Ĉ(q, q̇) q̇ + ĝ(q))                        (one RNEA pass of the nominal model)
//! ```
//!
//! With an exact model the error obeys `ë + K_d ė + K_p e = 0` per joint; the default gains
//! `K_p = 100 s⁻²`, `K_d = 20 s⁻¹` are critically damped at ω_n = 10 rad/s. The trajectory
//! starts at rest at the initial pose, so the error starts at zero.

pub mod config;

use crate::control::saturate_slice;
use crate::dynamics::{self, Data, Model};
use crate::error::{check_finite, check_len, Result, UvsError};
use crate::identify::FourierTrajectory;
use crate::wang_liu::N_MAX;

/// The commanded joint acceleration of computed torque,
/// `v_j = q̈_d,j + K_d,j (q̇_d,j − q̇_j) + K_p,j (q_d,j − q_j)` (Spong et al. 2006, eq. (8.21)),
/// written to `v` (all slices of the same length).
#[allow(clippy::too_many_arguments)]
pub fn commanded_acceleration(
    q_d: &[f64],
    dq_d: &[f64],
    ddq_d: &[f64],
    q: &[f64],
    dq: &[f64],
    kp: &[f64],
    kd: &[f64],
    v: &mut [f64],
) {
    for (j, vj) in v.iter_mut().enumerate() {
        *vj = ddq_d[j] + kd[j] * (dq_d[j] - dq[j]) + kp[j] * (q_d[j] - q[j]);
    }
}

/// Computed-torque tracking of a [`FourierTrajectory`] on a nominal model, torques saturated at
/// the limits. Model (nominal dynamics, gains, limits, trajectory) fixed at construction; the
/// state is the last desired point and the saturation flag. `step` allocates nothing.
pub struct JointTrackingController {
    model: Model,
    data: Data,
    traj: FourierTrajectory,
    kp: [f64; N_MAX],
    kd: [f64; N_MAX],
    tau_limit: [f64; N_MAX],
    n: usize,
    q_d: [f64; N_MAX],
    dq_d: [f64; N_MAX],
    ddq_d: [f64; N_MAX],
    v: [f64; N_MAX],
    saturated: bool,
}

impl JointTrackingController {
    /// `nominal`: the controller's model of the arm (its inertial parameters are the law's
    /// knowledge); `kp`, `kd`, `tau_limit`: one positive value per active joint.
    pub fn new(
        nominal: Model,
        traj: FourierTrajectory,
        kp: &[f64],
        kd: &[f64],
        tau_limit: &[f64],
    ) -> Result<Self> {
        let n = nominal.dof();
        if n == 0 || n > N_MAX {
            return Err(UvsError::Domain {
                arg: "model",
                reason: "1 to 7 active joints",
            });
        }
        check_len("trajectory.dof", n, traj.dof())?;
        check_len("kp", n, kp.len())?;
        check_len("kd", n, kd.len())?;
        check_len("tau_limit", n, tau_limit.len())?;
        let positive = |v: &[f64]| v.iter().all(|x| x.is_finite() && *x > 0.0);
        if !(positive(kp) && positive(kd) && positive(tau_limit)) {
            return Err(UvsError::Domain {
                arg: "gains",
                reason: "kp, kd and the torque limits must be positive and finite",
            });
        }
        let fill = |v: &[f64]| {
            let mut a = [0.0; N_MAX];
            a[..n].copy_from_slice(v);
            a
        };
        let data = Data::new(&nominal);
        let mut c = JointTrackingController {
            model: nominal,
            data,
            kp: fill(kp),
            kd: fill(kd),
            tau_limit: fill(tau_limit),
            n,
            traj,
            q_d: [0.0; N_MAX],
            dq_d: [0.0; N_MAX],
            ddq_d: [0.0; N_MAX],
            v: [0.0; N_MAX],
            saturated: false,
        };
        c.traj
            .eval(0.0, &mut c.q_d[..n], &mut c.dq_d[..n], &mut c.ddq_d[..n]);
        Ok(c)
    }

    /// Number of active joints.
    pub fn dof(&self) -> usize {
        self.n
    }

    /// The tracked trajectory.
    pub fn trajectory(&self) -> &FourierTrajectory {
        &self.traj
    }

    /// The desired position, velocity and acceleration of the last step.
    pub fn desired(&self) -> (&[f64], &[f64], &[f64]) {
        let n = self.n;
        (&self.q_d[..n], &self.dq_d[..n], &self.ddq_d[..n])
    }

    /// Whether the last step clamped a torque.
    pub fn saturated(&self) -> bool {
        self.saturated
    }

    /// One control period at time `t`: the saturated computed torque for the joint state
    /// `q`, `dq` (length [`JointTrackingController::dof`]) into `tau`.
    pub fn step(&mut self, t: f64, q: &[f64], dq: &[f64], tau: &mut [f64]) -> Result<()> {
        let n = self.n;
        check_len("q", n, q.len())?;
        check_len("dq", n, dq.len())?;
        check_len("tau", n, tau.len())?;
        check_finite("t", &[t])?;
        check_finite("q", q)?;
        check_finite("dq", dq)?;
        self.traj.eval(
            t,
            &mut self.q_d[..n],
            &mut self.dq_d[..n],
            &mut self.ddq_d[..n],
        );
        commanded_acceleration(
            &self.q_d[..n],
            &self.dq_d[..n],
            &self.ddq_d[..n],
            q,
            dq,
            &self.kp[..n],
            &self.kd[..n],
            &mut self.v[..n],
        );
        dynamics::rnea(&self.model, &mut self.data, q, dq, &self.v[..n], tau)?;
        check_finite("tau", tau).map_err(|_| UvsError::Singular {
            what: "computed torque is not finite",
        })?;
        self.saturated = saturate_slice(tau, &self.tau_limit[..n]);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::plant::Plant;

    fn arm() -> Model {
        let urdf = include_str!("../../../../../python/uvs/robots/data/gen3.urdf");
        Model::from_urdf_str(
            urdf,
            "base_link",
            "target_link",
            Some(&["joint_1", "joint_2", "joint_4", "joint_6"]),
            &[("joint_3", 0.0), ("joint_5", 0.0), ("joint_7", 0.0)],
        )
        .unwrap()
    }

    fn traj(q0: &[f64]) -> FourierTrajectory {
        let a = [
            0.3, -0.1, 0.2, 0.1, 0.4, -0.2, 0.05, 0.1, -0.3, 0.2, 0.1, 0.0,
        ];
        let b = [
            0.1, 0.2, -0.1, -0.2, 0.1, 0.3, 0.2, -0.1, 0.0, 0.1, 0.1, 0.2,
        ];
        FourierTrajectory::new(4.0, 3, q0, &a, &b).unwrap()
    }

    #[test]
    fn commanded_acceleration_is_the_pd_corrected_feedforward() {
        let mut v = [0.0; 2];
        commanded_acceleration(
            &[1.0, -1.0],
            &[0.5, 0.0],
            &[2.0, 3.0],
            &[0.9, -1.2],
            &[0.4, 0.1],
            &[100.0, 50.0],
            &[20.0, 10.0],
            &mut v,
        );
        // 2 + 20·0.1 + 100·0.1 = 14;  3 + 10·(−0.1) + 50·0.2 = 12
        assert!(
            (v[0] - 14.0).abs() < 1e-12 && (v[1] - 12.0).abs() < 1e-12,
            "{v:?}"
        );
    }

    #[test]
    fn on_the_trajectory_the_torque_is_the_inverse_dynamics_of_the_desired_motion() {
        let model = arm();
        let q0 = [0.0, 0.5, 0.5, 0.57];
        let tr = traj(&q0);
        let mut c = JointTrackingController::new(
            model.clone(),
            tr.clone(),
            &[100.0; 4],
            &[20.0; 4],
            &[1e3; 4],
        )
        .unwrap();
        let mut data = Data::new(&model);
        let (mut q, mut dq, mut ddq) = ([0.0; 4], [0.0; 4], [0.0; 4]);
        let (mut tau, mut tau_ref) = ([0.0; 4], [0.0; 4]);
        for t in [0.0, 0.7, 2.3] {
            tr.eval(t, &mut q, &mut dq, &mut ddq);
            c.step(t, &q, &dq, &mut tau).unwrap();
            dynamics::rnea(&model, &mut data, &q, &dq, &ddq, &mut tau_ref).unwrap();
            for j in 0..4 {
                assert!((tau[j] - tau_ref[j]).abs() < 1e-9 * (1.0 + tau_ref[j].abs()));
            }
            assert_eq!(c.desired().0, &q[..]);
        }
        // off the trajectory: the PD terms through the mass matrix
        tr.eval(1.0, &mut q, &mut dq, &mut ddq);
        let q_off = [q[0] - 0.01, q[1], q[2] + 0.02, q[3]];
        c.step(1.0, &q_off, &dq, &mut tau).unwrap();
        let v: Vec<f64> = (0..4).map(|j| ddq[j] + 100.0 * (q[j] - q_off[j])).collect();
        dynamics::rnea(&model, &mut data, &q_off, &dq, &v, &mut tau_ref).unwrap();
        for j in 0..4 {
            assert!((tau[j] - tau_ref[j]).abs() < 1e-9 * (1.0 + tau_ref[j].abs()));
        }
    }

    #[test]
    fn tracks_on_the_plant_saturates_and_rejects_bad_input() {
        let model = arm();
        let q0 = [0.0, 0.5, 0.5, 0.57];
        let tr = traj(&q0);
        let lim = [39.0, 39.0, 39.0, 9.0];
        let mut c =
            JointTrackingController::new(model.clone(), tr.clone(), &[100.0; 4], &[20.0; 4], &lim)
                .unwrap();
        let marker = [[0.0; 3]; 4];
        let mut plant = Plant::new(model.clone(), "target_link", &marker, 0.0, 0.0, &q0).unwrap();
        let (mut qd, mut dqd, mut ddqd) = ([0.0; 4], [0.0; 4], [0.0; 4]);
        let mut tau = [0.0; 4];
        let dt = 1e-3;
        let mut worst = 0.0f64;
        for k in 0..4000 {
            let t = k as f64 * dt;
            let (q, dq) = (plant.q().to_vec(), plant.dq().to_vec());
            c.step(t, &q, &dq, &mut tau).unwrap();
            tr.eval(t, &mut qd, &mut dqd, &mut ddqd);
            for j in 0..4 {
                worst = worst.max((qd[j] - q[j]).abs());
                assert!(tau[j].abs() <= lim[j]);
            }
            plant.step(&tau, dt).unwrap();
        }
        // exact model: only the integrator's O(dt) error remains
        assert!(worst < 1e-3, "tracking error {worst}");
        // saturation
        let mut c = JointTrackingController::new(
            model.clone(),
            tr.clone(),
            &[100.0; 4],
            &[20.0; 4],
            &[0.5; 4],
        )
        .unwrap();
        c.step(0.0, &q0, &[0.0; 4], &mut tau).unwrap();
        assert!(c.saturated() && tau.iter().all(|t| t.abs() <= 0.5));
        // bad input is an error, not a panic
        assert!(c.step(0.0, &q0[..3], &[0.0; 3], &mut tau[..3]).is_err());
        assert!(c.step(f64::NAN, &q0, &[0.0; 4], &mut tau).is_err());
        assert!(c.step(0.0, &[f64::NAN; 4], &[0.0; 4], &mut tau).is_err());
        assert!(JointTrackingController::new(
            model.clone(),
            tr.clone(),
            &[0.0; 4],
            &[20.0; 4],
            &lim
        )
        .is_err());
        assert!(JointTrackingController::new(model, tr, &[1.0; 3], &[20.0; 4], &lim).is_err());
    }
}
