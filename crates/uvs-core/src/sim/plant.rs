//! The Rust plant: forward dynamics of a URDF arm with its true parameters, integrated at the
//! control rate, carrying a square planar marker on a chosen link.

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
}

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
        Ok(Plant {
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
        for ((q, v), a) in self
            .q
            .iter_mut()
            .zip(self.dq.iter_mut())
            .zip(self.ddq.iter())
        {
            *v += dt * a;
            *q += dt * *v;
        }
        if self.q.iter().chain(self.dq.iter()).any(|v| !v.is_finite()) {
            return Err(UvsError::NonFinite { arg: "plant state" });
        }
        Ok(())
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
