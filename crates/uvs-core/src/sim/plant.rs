//! The Rust plant: forward dynamics of a URDF arm with its true parameters, integrated at the
//! control rate, carrying a square planar marker on a chosen link, with the URDF's joint
//! position limits enforced as PyBullet enforces them.
//!
//! Joint limits, as measured in PyBullet (`docs/robustness.md`): a revolute joint with
//! `lower < upper` gets a unilateral velocity constraint once it is at or past a limit at the
//! start of a step (no speculative contact: a fast joint crosses its limit by `dt·q̇` in the
//! step it reaches it); the constraint then asks for the velocity `q̇⁺ = ERP·(limit − q)/dt`
//! (ERP = 0.2, Bullet's default `erp2`) or anything pointing back inside, through a joint
//! impulse that reaches every joint through `M⁻¹` (projected Gauss–Seidel on the active rows,
//! as Bullet's solver). The velocity limit of the URDF is *not* enforced (PyBullet does not clamp
//! a torque-controlled joint's speed); continuous joints have no limit.

use crate::dynamics::{self, Data, Model};
use crate::error::{check_finite, check_len, Result, UvsError};
use nalgebra::Vector3;

/// Joint-space state and the integrator of the true arm.
pub struct Plant {
    model: Model,
    data: Data,
    q: Vec<f64>,
    dq: Vec<f64>,
    ddq: Vec<f64>,
    damping: f64,
    target_link: usize,
    marker: [Vector3<f64>; 4],
    jac: Vec<f64>,
    /// Position limits of the active joints (`±∞` where there are none).
    lower: Vec<f64>,
    upper: Vec<f64>,
}

/// Error-reduction parameter of the joint-limit constraint (Bullet's default `erp2`).
pub const JOINT_LIMIT_ERP: f64 = 0.2;
const PGS_ITERATIONS: usize = 100;

impl Plant {
    /// `model`: the true arm (active joints only); `target_link`: the link carrying the marker,
    /// whose four corners `marker` are given in that link's frame (top-left, top-right,
    /// bottom-right, bottom-left seen from the marker's face: the order of OpenCV's ArUco
    /// corners); `damping`: viscous joint damping (N·m·s/rad); `payload_kg`: a point mass added
    /// at the target link's origin (not known to any controller).
    pub fn new(
        model: Model,
        target_link: &str,
        marker: &[[f64; 3]; 4],
        damping: f64,
        payload_kg: f64,
        q0: &[f64],
    ) -> Result<Self> {
        let n = model.dof();
        check_len("q0", n, q0.len())?;
        check_finite("q0", q0)?;
        check_finite("plant", &[damping, payload_kg])?;
        for c in marker {
            check_finite("marker", c)?;
        }
        if damping < 0.0 || payload_kg < 0.0 {
            return Err(UvsError::Domain {
                arg: "plant",
                reason: "damping and payload must be non-negative",
            });
        }
        let link = model.link_index(target_link)?;
        let model = if payload_kg > 0.0 {
            with_point_mass(model, link, payload_kg)?
        } else {
            model
        };
        let data = Data::new(&model);
        let (mut lower, mut upper) = (vec![f64::NEG_INFINITY; n], vec![f64::INFINITY; n]);
        for (i, l) in model.joint_limits().iter().enumerate().take(n) {
            if l.lower.is_finite() && l.upper.is_finite() && l.lower < l.upper {
                lower[i] = l.lower;
                upper[i] = l.upper;
            }
        }
        Ok(Plant {
            lower,
            upper,
            data,
            q: q0.to_vec(),
            dq: vec![0.0; n],
            ddq: vec![0.0; n],
            damping,
            target_link: link,
            marker: marker.map(Vector3::from),
            jac: vec![0.0; 3 * n],
            model,
        })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }
    pub fn q(&self) -> &[f64] {
        &self.q
    }
    pub fn dq(&self) -> &[f64] {
        &self.dq
    }
    pub fn ddq(&self) -> &[f64] {
        &self.ddq
    }

    /// Resets the state.
    pub fn reset(&mut self, q: &[f64], dq: &[f64]) -> Result<()> {
        check_len("q", self.q.len(), q.len())?;
        check_len("dq", self.dq.len(), dq.len())?;
        check_finite("q", q)?;
        check_finite("dq", dq)?;
        self.q.copy_from_slice(q);
        self.dq.copy_from_slice(dq);
        Ok(())
    }

    /// Advances by `dt` under joint torques `tau` (semi-implicit Euler on the forward dynamics,
    /// with viscous damping `−d q̇` added to the torque).
    pub fn step(&mut self, tau: &[f64], dt: f64) -> Result<()> {
        let n = self.q.len();
        check_len("tau", n, tau.len())?;
        check_finite("tau", tau)?;
        let mut tau_eff = [0.0; crate::wang_liu::N_MAX];
        for ((te, t), v) in tau_eff.iter_mut().zip(tau.iter()).zip(self.dq.iter()) {
            *te = t - self.damping * v;
        }
        dynamics::forward_dynamics(
            &self.model,
            &mut self.data,
            &self.q,
            &self.dq,
            &tau_eff[..n],
            &mut self.ddq,
        )?;
        for (v, a) in self.dq.iter_mut().zip(self.ddq.iter()) {
            *v += dt * a;
        }
        self.joint_limit_impulses(dt)?;
        for (q, v) in self.q.iter_mut().zip(self.dq.iter()) {
            *q += dt * *v;
        }
        if self.q.iter().chain(self.dq.iter()).any(|v| !v.is_finite()) {
            return Err(UvsError::NonFinite { arg: "plant state" });
        }
        Ok(())
    }

    /// The joint-limit constraint on the velocities `dq` after the unconstrained update (see the
    /// module's documentation); allocation-free.
    fn joint_limit_impulses(&mut self, dt: f64) -> Result<()> {
        const N: usize = crate::wang_liu::N_MAX;
        let n = self.q.len();
        // active rows: (joint, target velocity, sign of the allowed impulse)
        let mut rows = [(0usize, 0.0f64, 0.0f64); N];
        let mut k = 0;
        for i in 0..n {
            let (q, lo, hi) = (self.q[i], self.lower[i], self.upper[i]);
            if hi - q <= 0.0 {
                rows[k] = (i, JOINT_LIMIT_ERP * (hi - q) / dt, -1.0);
                k += 1;
            } else if q - lo <= 0.0 {
                rows[k] = (i, JOINT_LIMIT_ERP * (lo - q) / dt, 1.0);
                k += 1;
            }
        }
        if k == 0 {
            return Ok(());
        }
        // columns of M⁻¹ for the active joints
        let mut cols = [[0.0f64; N]; N];
        for (r, col) in rows[..k].iter().zip(cols.iter_mut()) {
            col[r.0] = 1.0;
            dynamics::solve_last_mass(&self.model, &self.data, &mut col[..n])?;
        }
        let mut lambda = [0.0f64; N];
        for _ in 0..PGS_ITERATIONS {
            let mut change = 0.0f64;
            for (r, (&(j, target, sign), col)) in rows[..k].iter().zip(cols.iter()).enumerate() {
                let a = col[j];
                if a.is_nan() || a <= 0.0 {
                    continue;
                }
                // the row is satisfied when sign·(dq_j − target) ≥ 0 with sign·λ ≥ 0
                let new = sign * (lambda[r] + (target - self.dq[j]) / a);
                let new = sign * new.max(0.0);
                let d = new - lambda[r];
                if d != 0.0 {
                    for (v, c) in self.dq.iter_mut().zip(col.iter()) {
                        *v += c * d;
                    }
                    lambda[r] = new;
                    change = change.max(d.abs());
                }
            }
            if change <= 1e-15 {
                break;
            }
        }
        Ok(())
    }

    /// The position limits of the active joints (`±∞` where there are none).
    pub fn position_limits(&self) -> (&[f64], &[f64]) {
        (&self.lower, &self.upper)
    }

    /// Marker corners in the world, in the order they were given (top-left, top-right,
    /// bottom-right, bottom-left seen from the face — the order of OpenCV's ArUco corners).
    pub fn marker_corners(&mut self) -> Result<[Vector3<f64>; 4]> {
        let pose = dynamics::link_pose(&self.model, &mut self.data, &self.q, self.target_link)?;
        Ok(self.marker.map(|c| pose.apply_point(&c)))
    }

    /// Pose of the target link: rotation columns and origin.
    pub fn target_pose(&mut self) -> Result<dynamics::Transform> {
        dynamics::link_pose(&self.model, &mut self.data, &self.q, self.target_link)
    }

    /// Index of the target link in the model.
    pub fn target_link(&self) -> usize {
        self.target_link
    }

    /// Position Jacobian (3×n, row-major) of a point of the target link given in its frame.
    pub fn target_point_jacobian(&mut self, point: &[f64; 3]) -> Result<&[f64]> {
        dynamics::point_jacobian(
            &self.model,
            &mut self.data,
            &self.q,
            self.target_link,
            point,
            &mut self.jac,
        )?;
        Ok(&self.jac)
    }
}

/// The model with a point mass `m` added at the origin of `link` (construction only).
pub fn with_point_mass(model: Model, link: usize, m: f64) -> Result<Model> {
    let lf = model.links().get(link).ok_or(UvsError::Domain {
        arg: "link",
        reason: "index out of range",
    })?;
    let body = lf.body.ok_or(UvsError::Domain {
        arg: "link",
        reason: "the payload link must move",
    })?;
    let c = lf.offset.p;
    let mut params = model.parameters().to_vec();
    let p = &mut params[10 * body..10 * body + 10];
    p[0] += m;
    p[1] += m * c.x;
    p[2] += m * c.y;
    p[3] += m * c.z;
    p[4] += m * (c.y * c.y + c.z * c.z);
    p[5] -= m * c.x * c.y;
    p[6] -= m * c.x * c.z;
    p[7] += m * (c.x * c.x + c.z * c.z);
    p[8] -= m * c.y * c.z;
    p[9] += m * (c.x * c.x + c.y * c.y);
    model.with_parameters(&params)
}

/// The joint trajectory of [`rollout`]: positions and velocities, each row-major
/// `(rows, n)`, row 0 the initial state; `failed` the step (and its error) that stopped it.
#[derive(Debug, Clone)]
pub struct Rollout {
    pub n: usize,
    pub q: Vec<f64>,
    pub dq: Vec<f64>,
    pub failed: Option<(usize, UvsError)>,
}

/// The plant of `scenario` (its URDF text `urdf`) driven open loop by the torque rows `tau`
/// (row-major, `steps × n`) from the scenario's `initial_q` at rest. For comparisons of the two
/// plants (joint limits, dynamics). Errors: the plant cannot be built, or `tau` is not finite
/// or not a whole number of rows; a step that fails ends the rollout (`Rollout::failed`).
pub fn rollout(scenario: &super::scenario::Scenario, urdf: &str, tau: &[f64]) -> Result<Rollout> {
    let s = scenario;
    let model = super::runner::scenario_model(s, urdf)?;
    let n = model.dof();
    let steps = tau.len() / n.max(1);
    check_len("tau", steps * n, tau.len())?;
    check_finite("tau", tau)?;
    let q0 = s
        .robot
        .initial_q
        .clone()
        .ok_or_else(|| UvsError::Model("scenario: robot.initial_q is required".into()))?;
    let (marker, _) = s.robot.marker_corners_local();
    let mut plant = Plant::new(
        model,
        s.robot.tip(),
        &marker,
        s.robot.damping,
        s.robot.payload_kg,
        &q0,
    )?;
    let mut out = Rollout {
        n,
        q: Vec::with_capacity((steps + 1) * n),
        dq: Vec::with_capacity((steps + 1) * n),
        failed: None,
    };
    out.q.extend_from_slice(plant.q());
    out.dq.extend_from_slice(plant.dq());
    for k in 0..steps {
        if let Err(e) = plant.step(&tau[k * n..(k + 1) * n], s.dt) {
            out.failed = Some((k, e));
            break;
        }
        out.q.extend_from_slice(plant.q());
        out.dq.extend_from_slice(plant.dq());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GEN3: &str = include_str!("../../../../python/uvs/robots/data/gen3.urdf");

    fn reduced_gen3() -> Plant {
        let active = ["joint_1", "joint_2", "joint_4", "joint_6"];
        let locked = [("joint_3", 0.0), ("joint_5", 0.0), ("joint_7", 0.0)];
        let model =
            Model::from_urdf_str(GEN3, "base_link", "target_link", Some(&active), &locked).unwrap();
        let marker = [[0.0, 0.0, 0.0]; 4];
        Plant::new(
            model,
            "target_link",
            &marker,
            0.0,
            0.0,
            &[0.0, 0.3, 1.2, -2.1],
        )
        .unwrap()
    }

    /// joint_6 pushed into its upper limit (2.23 rad) by a constant 3 N·m while a PD holds the
    /// others: it crosses the limit only in the step that reaches it (by `dt·q̇`, as PyBullet),
    /// is then brought back at the ERP rate and rests on the limit, never beyond that first
    /// penetration; the continuous joint_1 has no limit.
    #[test]
    fn a_joint_driven_into_its_limit_stops_there() {
        let mut p = reduced_gen3();
        let (dt, hi) = (1e-3, 2.23);
        assert_eq!(p.position_limits().1[3], hi);
        assert_eq!(p.position_limits().0[0], f64::NEG_INFINITY);
        let q0 = p.q().to_vec();
        let (mut max_q, mut first_pen, mut v_impact) = (f64::NEG_INFINITY, None, 0.0);
        for k in 0..3000 {
            let (q, dq) = (p.q().to_vec(), p.dq().to_vec());
            let mut tau: Vec<f64> = (0..4)
                .map(|i| -200.0 * (q[i] - q0[i]) - 20.0 * dq[i])
                .collect();
            tau[3] = 3.0;
            p.step(&tau, dt).unwrap();
            let qj = p.q()[3];
            if qj > hi && first_pen.is_none() {
                first_pen = Some((k, qj - hi));
                v_impact = dq[3];
            }
            max_q = max_q.max(qj);
        }
        let (k, pen) = first_pen.expect("the joint reached its limit");
        assert!(v_impact > 10.0, "a fast impact: {v_impact} rad/s");
        assert!(pen > 0.0 && pen < dt * (v_impact + 1.0), "{pen}");
        assert!(
            (max_q - hi - pen).abs() < 1e-12,
            "never beyond the first penetration"
        );
        assert!(k < 1000);
        assert!(
            (p.q()[3] - hi).abs() < 1e-9 && p.dq()[3].abs() < 1e-6,
            "{:?}",
            p.q()
        );
        // a continuous joint spins freely past ±π
        let mut p = reduced_gen3();
        for _ in 0..3000 {
            let (q, dq) = (p.q().to_vec(), p.dq().to_vec());
            let mut tau: Vec<f64> = (0..4)
                .map(|i| -200.0 * (q[i] - q0[i]) - 20.0 * dq[i])
                .collect();
            tau[0] = 30.0;
            p.step(&tau, dt).unwrap();
        }
        assert!(p.q()[0] > 2.0 * std::f64::consts::PI, "{}", p.q()[0]);
    }

    #[test]
    fn rollout_starts_at_rest_and_follows_the_torques() {
        let toml = include_str!("../../../../python/uvs/scenarios/leite-translation.toml");
        let s = crate::sim::scenario::Scenario::from_toml(toml).unwrap();
        let n = super::super::runner::scenario_model(&s, GEN3)
            .unwrap()
            .dof();
        let tau = vec![0.5; 3 * n];
        let r = rollout(&s, GEN3, &tau).unwrap();
        assert!(r.failed.is_none());
        assert_eq!((r.n, r.q.len(), r.dq.len()), (n, 4 * n, 4 * n));
        assert!(r.dq[..n].iter().all(|v| *v == 0.0));
        assert!(r.dq[3 * n..].iter().any(|v| *v != 0.0));
        // a torque table that is not whole rows, or not finite, is refused
        assert!(matches!(
            rollout(&s, GEN3, &tau[..n + 1]),
            Err(UvsError::Shape { arg: "tau", .. })
        ));
        let mut bad = tau.clone();
        bad[1] = f64::NAN;
        assert!(rollout(&s, GEN3, &bad).is_err());
    }
}
