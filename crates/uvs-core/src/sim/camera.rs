//! An ideal pinhole camera with a configurable pose, intrinsics, frame rate, latency and pixel
//! noise: the Rust plant's vision sensor.
//!
//! Conventions (OpenCV): camera `x` right, `y` down, `z` forward; pixel `(u, v)` with
//! `u = f_x x/z + c_x`, `v = f_y y/z + c_y`. The 3×4 projection matrix `M = K [R_cw | t_cw]` is the
//! Wang & Liu unknown (eq. 2–3).

use crate::error::{check_finite, Result, UvsError};
use nalgebra::{Matrix3, Matrix3x4, Vector2, Vector3};

/// Intrinsics and extrinsics of a pinhole camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// World-to-camera rotation (rows: camera axes in world coordinates).
    pub r_cw: Matrix3<f64>,
    /// World-to-camera translation: `p_c = R_cw p_w + t_cw`.
    pub t_cw: Vector3<f64>,
    pub width: u32,
    pub height: u32,
}

impl PinholeCamera {
    /// A camera at `position` looking at `look_at`, with `up` pointing up in the image and a
    /// vertical field of view `fov_deg` (square pixels, principal point at the image centre —
    /// what PyBullet's `computeProjectionMatrixFOV` renders).
    pub fn look_at(
        position: [f64; 3],
        look_at: [f64; 3],
        up: [f64; 3],
        fov_deg: f64,
        width: u32,
        height: u32,
    ) -> Result<Self> {
        check_finite("camera.position", &position)?;
        check_finite("camera.look_at", &look_at)?;
        check_finite("camera.up", &up)?;
        check_finite("camera.fov_deg", &[fov_deg])?;
        if !(fov_deg > 0.0 && fov_deg < 179.0) {
            return Err(UvsError::Domain {
                arg: "camera.fov_deg",
                reason: "must be in (0, 179)",
            });
        }
        if width == 0 || height == 0 {
            return Err(UvsError::Domain {
                arg: "camera.width",
                reason: "image size must be positive",
            });
        }
        let p = Vector3::from(position);
        let z = Vector3::from(look_at) - p;
        let zn = z.norm();
        if zn < 1e-9 {
            return Err(UvsError::Domain {
                arg: "camera.look_at",
                reason: "must differ from the position",
            });
        }
        let z = z / zn;
        let up = Vector3::from(up);
        let x = z.cross(&up);
        let xn = x.norm();
        if xn < 1e-9 {
            return Err(UvsError::Domain {
                arg: "camera.up",
                reason: "must not be parallel to the viewing direction",
            });
        }
        let x = x / xn;
        let y = z.cross(&x);
        let r_cw = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        let fy = 0.5 * height as f64 / (0.5 * fov_deg.to_radians()).tan();
        Ok(PinholeCamera {
            fx: fy,
            fy,
            cx: 0.5 * width as f64,
            cy: 0.5 * height as f64,
            r_cw,
            t_cw: -(r_cw * p),
            width,
            height,
        })
    }

    /// The camera of a scenario's `[camera]` table: the pose from `position`, `look_at`, `up`;
    /// intrinsics `fx`, `fy`, `cx`, `cy` where given, else from `fov_deg` (square pixels, centred
    /// principal point).
    pub fn from_config(c: &super::scenario::CameraConfig) -> Result<Self> {
        let mut cam = Self::look_at(c.position, c.look_at, c.up, c.fov_deg, c.width, c.height)?;
        if let (Some(fx), Some(fy)) = (c.fx, c.fy) {
            check_finite("camera.fx", &[fx, fy])?;
            if fx <= 0.0 || fy <= 0.0 {
                return Err(UvsError::Domain {
                    arg: "camera.fx",
                    reason: "focal lengths must be positive (px)",
                });
            }
            cam.fx = fx;
            cam.fy = fy;
        }
        if let Some(cx) = c.cx {
            check_finite("camera.cx", &[cx])?;
            cam.cx = cx;
        }
        if let Some(cy) = c.cy {
            check_finite("camera.cy", &[cy])?;
            cam.cy = cy;
        }
        Ok(cam)
    }

    /// The intrinsic matrix `K`.
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// The projection matrix `M = K [R_cw | t_cw]`.
    pub fn projection_matrix(&self) -> Matrix3x4<f64> {
        let mut rt = Matrix3x4::zeros();
        rt.fixed_columns_mut::<3>(0).copy_from(&self.r_cw);
        rt.set_column(3, &self.t_cw);
        self.k() * rt
    }

    /// A world point in camera coordinates.
    pub fn to_camera(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.r_cw * p + self.t_cw
    }

    /// Camera centre in world coordinates.
    pub fn position(&self) -> Vector3<f64> {
        -(self.r_cw.transpose() * self.t_cw)
    }

    /// Pixel of a world point, or `None` when it is behind the camera.
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        let c = self.to_camera(p);
        if c.z <= 1e-9 {
            return None;
        }
        Some(Vector2::new(
            self.fx * c.x / c.z + self.cx,
            self.fy * c.y / c.z + self.cy,
        ))
    }

    /// Whether a pixel lies inside the image.
    pub fn in_image(&self, px: &Vector2<f64>) -> bool {
        px.x >= 0.0 && px.y >= 0.0 && px.x <= self.width as f64 && px.y <= self.height as f64
    }
}

/// Polygon area (shoelace) of four image points, in px².
pub fn quad_area(c: &[Vector2<f64>; 4]) -> f64 {
    let mut s = 0.0;
    for i in 0..4 {
        let a = c[i];
        let b = c[(i + 1) % 4];
        s += a.x * b.y - a.y * b.x;
    }
    0.5 * s.abs()
}

/// Intersection of the diagonals of a quadrilateral: the image of the centre of a planar square
/// under any perspective projection.
pub fn quad_centroid(c: &[Vector2<f64>; 4]) -> Option<Vector2<f64>> {
    let (p, r) = (c[0], c[2] - c[0]);
    let (q, s) = (c[1], c[3] - c[1]);
    let den = r.x * s.y - r.y * s.x;
    if den.abs() < 1e-12 {
        return None;
    }
    let t = ((q - p).x * s.y - (q - p).y * s.x) / den;
    Some(p + r * t)
}

/// A small deterministic PRNG (xorshift64*) with Gaussian samples (Box–Muller); no allocation.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
    spare: Option<f64>,
}

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng {
            state: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
            spare: None,
        }
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        let mut x = self.state;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.state = x;
        (x.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        if let Some(v) = self.spare.take() {
            return v;
        }
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

/// One camera frame: the four marker corners and the target centre in pixels, the time the
/// frame was exposed, or `visible = false` when the marker is not (entirely) in view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub t_capture: f64,
    pub visible: bool,
    pub corners: [Vector2<f64>; 4],
    pub centroid: Vector2<f64>,
    pub area: f64,
}

const QUEUE: usize = 64;

/// The timing and the noise of a camera, the one implementation both plants use: frame `i` is
/// exposed at the first control period at or after `i / rate_hz` (frames that would fall inside
/// one period are skipped), delivered `latency_s` after its exposure, and carries independent
/// Gaussian noise of standard deviation `noise_px` on each corner coordinate — eight draws per
/// exposed frame, visible or not, in exposure order (so the noise stream depends on the frame
/// index only). With a drop rate `r` ([`FrameClock::with_drop_rate`]) each exposed frame is lost
/// (never delivered) with probability `r`, one uniform draw per exposed frame from a second stream
/// of the clock (seeded with `seed ^ CAMERA_DROP_SALT`, so the noise stream does not depend on
/// `r`). The Rust plant projects the marker through [`CameraSim`]; the PyBullet lab renders and
/// detects, and asks this clock when to expose, whether the frame is dropped, when to deliver and
/// how much noise to add.
#[derive(Debug, Clone)]
pub struct FrameClock {
    period: f64,
    latency_s: f64,
    noise_px: f64,
    drop_rate: f64,
    next_capture: f64,
    exposed: u64,
    dropped: u64,
    rng: Rng,
    drop_rng: Rng,
}

/// Mixed into a scenario's seed for the camera noise (so it is independent of the estimate draws).
pub const CAMERA_SEED_SALT: u64 = 0xC0FFEE;
/// Mixed into a scenario's seed for the dropped-frame draws.
pub const CAMERA_DROP_SALT: u64 = 0xD809_F4A3;

/// One exposure of a [`FrameClock`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exposure {
    /// Index of the frame (0, 1, ... in exposure order, dropped frames included).
    pub index: u64,
    /// When the frame is delivered (exposure time + latency).
    pub t_deliver: f64,
    /// Whether the frame is lost (never delivered).
    pub dropped: bool,
}

impl FrameClock {
    /// `rate_hz > 0`, `latency_s ≥ 0`, `noise_px ≥ 0`; `seed` is the scenario's seed (the noise
    /// stream is seeded with `seed ^ CAMERA_SEED_SALT`).
    pub fn new(rate_hz: f64, latency_s: f64, noise_px: f64, seed: u64) -> Result<Self> {
        check_finite("camera.rate_hz", &[rate_hz, latency_s, noise_px])?;
        if rate_hz <= 0.0 || latency_s < 0.0 || noise_px < 0.0 {
            return Err(UvsError::Domain {
                arg: "camera.rate_hz",
                reason: "rate must be positive, latency and noise non-negative",
            });
        }
        Ok(FrameClock {
            period: 1.0 / rate_hz,
            latency_s,
            noise_px,
            drop_rate: 0.0,
            next_capture: 0.0,
            exposed: 0,
            dropped: 0,
            rng: Rng::new(seed ^ CAMERA_SEED_SALT),
            drop_rng: Rng::new(seed ^ CAMERA_DROP_SALT),
        })
    }

    /// The clock with each exposed frame dropped with probability `drop_rate` (0 ≤ r < 1).
    pub fn with_drop_rate(mut self, drop_rate: f64) -> Result<Self> {
        if !(drop_rate.is_finite() && (0.0..1.0).contains(&drop_rate)) {
            return Err(UvsError::Domain {
                arg: "camera.drop_rate",
                reason: "must be in [0, 1)",
            });
        }
        self.drop_rate = drop_rate;
        Ok(self)
    }

    /// Whether a frame is due at time `t` (then call [`FrameClock::expose`]).
    pub fn due(&self, t: f64) -> bool {
        t + 1e-12 >= self.next_capture
    }

    /// Registers the exposure of a frame at `t`: its index, delivery time and whether it is
    /// dropped (one draw of the drop stream per exposure when the drop rate is positive).
    pub fn expose(&mut self, t: f64) -> Exposure {
        self.next_capture += self.period;
        if self.next_capture <= t {
            self.next_capture = t + self.period;
        }
        let index = self.exposed;
        self.exposed += 1;
        let dropped = self.drop_rate > 0.0 && self.drop_rng.uniform() < self.drop_rate;
        if dropped {
            self.dropped += 1;
        }
        Exposure {
            index,
            t_deliver: t + self.latency_s,
            dropped,
        }
    }

    /// Whether a frame to be delivered at `t_deliver` is due at `t`.
    pub fn deliverable(&self, t_deliver: f64, t: f64) -> bool {
        t_deliver <= t + 1e-12
    }

    /// The pixel noise of one exposed frame (eight draws), added to `corners`.
    pub fn add_noise(&mut self, corners: &mut [Vector2<f64>; 4]) {
        for c in corners.iter_mut() {
            let n = Vector2::new(self.rng.normal(), self.rng.normal());
            *c += n * self.noise_px;
        }
    }

    /// Frames exposed so far.
    pub fn exposed(&self) -> u64 {
        self.exposed
    }
    /// Frames dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
    /// The drop probability.
    pub fn drop_rate(&self) -> f64 {
        self.drop_rate
    }
    /// The frame period (s), latency (s) and noise (px).
    pub fn period(&self) -> f64 {
        self.period
    }
    pub fn latency_s(&self) -> f64 {
        self.latency_s
    }
    pub fn noise_px(&self) -> f64 {
        self.noise_px
    }
}

/// The Rust plant's camera: a [`FrameClock`] and the exact projection of the marker's corners,
/// with the frames in flight (allocation-free).
#[derive(Debug, Clone)]
pub struct CameraSim {
    pub camera: PinholeCamera,
    pub clock: FrameClock,
    queue: [Option<(f64, Frame)>; QUEUE],
}

impl CameraSim {
    pub fn new(
        camera: PinholeCamera,
        rate_hz: f64,
        latency_s: f64,
        noise_px: f64,
        seed: u64,
    ) -> Result<Self> {
        let clock = FrameClock::new(rate_hz, latency_s, noise_px, seed)?;
        if latency_s * rate_hz > (QUEUE - 2) as f64 {
            return Err(UvsError::Domain {
                arg: "camera.latency_s",
                reason: "too many frames in flight",
            });
        }
        Ok(CameraSim {
            camera,
            clock,
            queue: [None; QUEUE],
        })
    }

    /// Whether a frame is due at time `t` (then call [`CameraSim::capture`]).
    pub fn due(&self, t: f64) -> bool {
        self.clock.due(t)
    }

    /// The camera with each exposed frame dropped with probability `drop_rate`.
    pub fn with_drop_rate(mut self, drop_rate: f64) -> Result<Self> {
        self.clock = self.clock.with_drop_rate(drop_rate)?;
        Ok(self)
    }

    /// Exposes a frame of the marker corners (world coordinates) at time `t`; `hidden`: the
    /// marker is not seen (an occlusion). Returns whether the frame was dropped.
    pub fn capture(&mut self, t: f64, corners_world: &[Vector3<f64>; 4], hidden: bool) -> bool {
        let e = self.clock.expose(t);
        let t_deliver = e.t_deliver;
        let mut px = [Vector2::zeros(); 4];
        let mut visible = !hidden;
        for (o, c) in px.iter_mut().zip(corners_world.iter()) {
            match self.camera.project(c) {
                Some(p) if self.camera.in_image(&p) => *o = p,
                _ => visible = false,
            }
        }
        self.clock.add_noise(&mut px);
        let centroid = quad_centroid(&px);
        let frame = Frame {
            t_capture: t,
            visible: visible && centroid.is_some(),
            corners: px,
            centroid: centroid.unwrap_or_else(Vector2::zeros),
            area: quad_area(&px),
        };
        if e.dropped {
            return true;
        }
        if let Some(slot) = self.queue.iter_mut().find(|s| s.is_none()) {
            *slot = Some((t_deliver, frame));
        }
        false
    }

    /// The newest frame whose latency has expired at time `t` (older expired frames are
    /// dropped, as a driver would).
    pub fn deliver(&mut self, t: f64) -> Option<Frame> {
        let mut best: Option<Frame> = None;
        for slot in self.queue.iter_mut() {
            if let Some((td, f)) = slot {
                if self.clock.deliverable(*td, t) {
                    if best.map(|b| f.t_capture > b.t_capture).unwrap_or(true) {
                        best = Some(*f);
                    }
                    *slot = None;
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_camera_projects_its_target_to_the_principal_point() {
        let cam = PinholeCamera::look_at(
            [0.5, -0.2, 2.0],
            [0.4, 0.0, 0.3],
            [0.0, 1.0, 0.0],
            50.0,
            640,
            480,
        )
        .unwrap();
        let px = cam.project(&Vector3::new(0.4, 0.0, 0.3)).unwrap();
        assert!((px - Vector2::new(320.0, 240.0)).norm() < 1e-9);
        let r = cam.r_cw;
        assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-12);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        assert!((cam.position() - Vector3::new(0.5, -0.2, 2.0)).norm() < 1e-12);
        // M reproduces the projection in homogeneous coordinates.
        let m = cam.projection_matrix();
        let p = Vector3::new(0.3, 0.1, 0.5);
        let h = m * p.push(1.0);
        let q = cam.project(&p).unwrap();
        assert!((Vector2::new(h.x / h.z, h.y / h.z) - q).norm() < 1e-9);
        // Up in the world is up (smaller v) in the image.
        let above = cam.project(&Vector3::new(0.4, 0.05, 0.3)).unwrap();
        assert!(above.y < 240.0);
    }

    #[test]
    fn diagonal_intersection_is_the_image_of_the_centre() {
        let cam = PinholeCamera::look_at(
            [0.3, 0.4, 1.5],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            60.0,
            640,
            480,
        )
        .unwrap();
        let centre = Vector3::new(0.05, -0.02, 0.1);
        let (e1, e2) = (
            Vector3::new(0.05, 0.01, 0.0),
            Vector3::new(-0.01, 0.04, 0.03),
        );
        let corners = [
            centre - e1 - e2,
            centre + e1 - e2,
            centre + e1 + e2,
            centre - e1 + e2,
        ]
        .map(|c| cam.project(&c).unwrap());
        let c = quad_centroid(&corners).unwrap();
        assert!((c - cam.project(&centre).unwrap()).norm() < 1e-9);
        let sq = [
            Vector2::new(0.0, 0.0),
            Vector2::new(2.0, 0.0),
            Vector2::new(2.0, 2.0),
            Vector2::new(0.0, 2.0),
        ];
        assert_eq!(quad_area(&sq), 4.0);
    }

    #[test]
    fn frames_arrive_at_the_rate_after_the_latency() {
        let cam = PinholeCamera::look_at(
            [0.0, 0.0, 2.0],
            [0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            50.0,
            640,
            480,
        )
        .unwrap();
        let mut sim = CameraSim::new(cam, 50.0, 0.03, 0.0, 1).unwrap();
        let corners = [
            Vector3::new(-0.05, -0.05, 0.0),
            Vector3::new(0.05, -0.05, 0.0),
            Vector3::new(0.05, 0.05, 0.0),
            Vector3::new(-0.05, 0.05, 0.0),
        ];
        let mut delivered = Vec::new();
        for k in 0..1000 {
            let t = k as f64 * 1e-3;
            if sim.due(t) {
                sim.capture(t, &corners, false);
            }
            if let Some(f) = sim.deliver(t) {
                assert!(f.visible);
                assert!((t - f.t_capture - 0.03).abs() < 1.5e-3);
                delivered.push(f.t_capture);
            }
        }
        assert!(
            (48..=50).contains(&delivered.len()),
            "{} frames",
            delivered.len()
        );
        assert!(delivered
            .windows(2)
            .all(|w| (w[1] - w[0] - 0.02).abs() < 1.5e-3));
    }

    #[test]
    fn marker_out_of_view_is_not_visible() {
        let cam = PinholeCamera::look_at(
            [0.0, 0.0, 2.0],
            [0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            50.0,
            640,
            480,
        )
        .unwrap();
        let mut sim = CameraSim::new(cam, 100.0, 0.0, 0.0, 1).unwrap();
        let far = [Vector3::new(5.0, 0.0, 0.0); 4];
        sim.capture(0.0, &far, false);
        assert!(!sim.deliver(0.0).unwrap().visible);
        assert!(
            PinholeCamera::look_at([0.0; 3], [0.0; 3], [0.0, 1.0, 0.0], 50.0, 640, 480).is_err()
        );
        assert!(
            PinholeCamera::look_at([0.0, 0.0, 1.0], [0.0; 3], [0.0, 0.0, 1.0], 50.0, 640, 480)
                .is_err()
        );
    }

    #[test]
    fn dropped_frames_follow_the_rate_and_leave_the_noise_stream_alone() {
        let mut a = FrameClock::new(100.0, 0.0, 1.0, 7).unwrap();
        let mut b = FrameClock::new(100.0, 0.0, 1.0, 7)
            .unwrap()
            .with_drop_rate(0.5)
            .unwrap();
        let mut c = b.clone();
        let mut drops = 0;
        for k in 0..4000 {
            let t = k as f64 * 0.01;
            let (ea, eb) = (a.expose(t), b.expose(t));
            assert!(!ea.dropped);
            assert_eq!(eb.dropped, c.expose(t).dropped); // deterministic per seed
            drops += usize::from(eb.dropped);
            let (mut na, mut nb) = ([Vector2::zeros(); 4], [Vector2::zeros(); 4]);
            a.add_noise(&mut na);
            b.add_noise(&mut nb);
            c.add_noise(&mut [Vector2::zeros(); 4]);
            assert_eq!(na, nb);
        }
        assert_eq!(drops as u64, b.dropped());
        assert!((1850..=2150).contains(&drops), "{drops} of 4000 dropped");
        assert!(FrameClock::new(100.0, 0.0, 0.0, 1)
            .unwrap()
            .with_drop_rate(1.0)
            .is_err());
    }

    #[test]
    fn gaussian_noise_has_the_requested_spread() {
        let mut rng = Rng::new(42);
        let n = 20000;
        let xs: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "mean {mean} var {var}"
        );
    }
}
