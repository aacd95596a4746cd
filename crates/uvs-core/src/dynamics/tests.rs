//! Tests of the dynamics: every identity for random states and random physically consistent
//! parameters, cross-checked against independent constructions (Lagrangian by finite differences
//! of the CRBA mass matrix and of the potential energy, Christoffel symbols, submatrices of the
//! full model for locked joints).

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::spatial::axis_rotation;
use super::*;

const GEN3: &str = include_str!("../../../../python/uvs/robots/data/gen3.urdf");
const GEN3_SEED: &str = include_str!("../../../../python/uvs/robots/data/gen3_seed.urdf");

/// A small deterministic generator (xorshift64*), so the tests need no extra crate.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545F4914F6CDD1D) >> 11) as f64) / ((1u64 << 53) as f64)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    fn vec(&mut self, n: usize, s: f64) -> Vec<f64> {
        (0..n).map(|_| self.uniform(-s, s)).collect()
    }
    /// Random physically consistent parameters of one body: a mass, a CoM, and an inertia
    /// `tr(Σ)·1 − Σ` from a random positive second-moment matrix Σ (so the triangle inequalities
    /// hold strictly).
    fn body_params(&mut self) -> [f64; 10] {
        let m = self.uniform(0.2, 3.0);
        let c = Vector3::new(
            self.uniform(-0.1, 0.1),
            self.uniform(-0.1, 0.1),
            self.uniform(-0.2, 0.2),
        );
        let axis = Vector3::new(
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
        )
        .normalize();
        let r = axis_rotation(&axis, self.uniform(-3.0, 3.0));
        let s = Matrix3::from_diagonal(&Vector3::new(
            m * self.uniform(1e-4, 5e-3),
            m * self.uniform(1e-4, 5e-3),
            m * self.uniform(1e-4, 5e-3),
        ));
        let sigma = r * s * r.transpose();
        let ic = Matrix3::identity() * sigma.trace() - sigma;
        Inertial {
            mass: m,
            com: c,
            inertia_com: ic,
        }
        .to_params()
    }
    fn params(&mut self, n: usize) -> Vec<f64> {
        (0..n).flat_map(|_| self.body_params()).collect()
    }
}

fn gen3() -> Model {
    Model::from_urdf_str(GEN3, "base_link", "target_link", None, &[]).unwrap()
}

fn gen3_reduced(xml: &str) -> Model {
    Model::from_urdf_str(
        xml,
        "base_link",
        "target_link",
        Some(&["joint_1", "joint_2", "joint_4", "joint_6"]),
        &[("joint_3", 0.0), ("joint_5", 0.0), ("joint_7", 0.0)],
    )
    .unwrap()
}

fn mat(n: usize, m: usize, v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(n, m, v)
}

fn mass(model: &Model, data: &mut Data, q: &[f64]) -> DMatrix<f64> {
    let n = model.dof();
    let mut m = vec![0.0; n * n];
    mass_matrix(model, data, q, &mut m).unwrap();
    mat(n, n, &m)
}

fn cor(model: &Model, data: &mut Data, q: &[f64], dq: &[f64]) -> DMatrix<f64> {
    let n = model.dof();
    let mut c = vec![0.0; n * n];
    coriolis_matrix(model, data, q, dq, &mut c).unwrap();
    mat(n, n, &c)
}

fn grav(model: &Model, data: &mut Data, q: &[f64]) -> DVector<f64> {
    let mut g = vec![0.0; model.dof()];
    gravity(model, data, q, &mut g).unwrap();
    DVector::from_vec(g)
}

fn inv(model: &Model, data: &mut Data, q: &[f64], dq: &[f64], ddq: &[f64]) -> DVector<f64> {
    let mut t = vec![0.0; model.dof()];
    rnea(model, data, q, dq, ddq, &mut t).unwrap();
    DVector::from_vec(t)
}

fn reg(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    dq: &[f64],
    dqr: &[f64],
    ddqr: &[f64],
) -> DMatrix<f64> {
    let n = model.dof();
    let mut y = vec![0.0; n * 10 * n];
    regressor(model, data, q, dq, dqr, ddqr, &mut y).unwrap();
    mat(n, 10 * n, &y)
}

fn shifted(q: &[f64], d: &[f64], h: f64) -> Vec<f64> {
    q.iter().zip(d).map(|(a, b)| a + h * b).collect()
}

fn unit(n: usize, k: usize) -> Vec<f64> {
    (0..n).map(|i| if i == k { 1.0 } else { 0.0 }).collect()
}

fn assert_close(a: &DMatrix<f64>, b: &DMatrix<f64>, tol: f64, what: &str) {
    let scale = 1.0 + b.amax();
    let err = (a - b).amax();
    assert!(
        err <= tol * scale,
        "{what}: error {err:e} (scale {scale:e})\n{a}\n{b}"
    );
}

fn assert_vclose(a: &DVector<f64>, b: &DVector<f64>, tol: f64, what: &str) {
    let scale = 1.0 + b.amax();
    let err = (a - b).amax();
    assert!(
        err <= tol * scale,
        "{what}: error {err:e} (scale {scale:e})\n{a}\n{b}"
    );
}

/// Potential energy `V(q) = −Σ gᵀ(m_b p_b + R_b h_b)` from forward kinematics alone.
fn potential(model: &Model, data: &mut Data, q: &[f64]) -> f64 {
    forward_kinematics(model, data, q).unwrap();
    let g = model.gravity_vector();
    (0..model.dof())
        .map(|b| {
            let p: [f64; 10] = model.parameters()[10 * b..10 * b + 10].try_into().unwrap();
            let ri = RigidInertia::from_params(&p);
            let x = &data.xworld[b];
            -g.dot(&(x.p * ri.m + x.r * ri.h))
        })
        .sum()
}

/// A 4-joint chain whose joint axes are not aligned with any frame axis (every component of
/// every axis non-zero), with rotated joint frames and offset centres of mass: exercises the
/// terms that an axis-aligned arm multiplies by zero.
const OBLIQUE: &str = r#"<robot name="oblique">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.03 -0.02 0.05"/><mass value="1.2"/>
    <inertia ixx="0.02" ixy="0.001" ixz="-0.002" iyy="0.025" iyz="0.0015" izz="0.018"/></inertial></link>
  <link name="b"><inertial><origin xyz="-0.01 0.04 0.12"/><mass value="0.9"/>
    <inertia ixx="0.015" ixy="-0.001" ixz="0.001" iyy="0.012" iyz="-0.002" izz="0.01"/></inertial></link>
  <link name="c"><inertial><origin xyz="0.02 0.01 0.08"/><mass value="0.7"/>
    <inertia ixx="0.008" ixy="0.0005" ixz="0.0007" iyy="0.009" iyz="0.0004" izz="0.006"/></inertial></link>
  <link name="d"><inertial><origin xyz="0.0 -0.03 0.04"/><mass value="0.4"/>
    <inertia ixx="0.004" ixy="0.0002" ixz="-0.0003" iyy="0.005" iyz="0.0001" izz="0.003"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0.05 0.02 0.1" rpy="0.2 -0.1 0.3"/><axis xyz="0.6 0.48 0.64"/>
    <limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0.0 0.1 0.2" rpy="-0.4 0.3 0.1"/><axis xyz="-0.3 0.8 0.52"/>
    <limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
  <joint name="j3" type="revolute"><parent link="b"/><child link="c"/>
    <origin xyz="0.1 -0.05 0.25" rpy="0.5 0.2 -0.6"/><axis xyz="0.7 -0.5 0.51"/>
    <limit lower="-3" upper="3" effort="30" velocity="2"/></joint>
  <joint name="j4" type="continuous"><parent link="c"/><child link="d"/>
    <origin xyz="-0.02 0.03 0.15" rpy="-0.2 0.6 0.4"/><axis xyz="0.36 0.48 -0.8"/>
    <limit effort="10" velocity="3"/></joint>
</robot>"#;

fn oblique() -> Model {
    Model::from_urdf_str(OBLIQUE, "base", "d", None, &[]).unwrap()
}

#[test]
fn the_oblique_test_arm_has_no_axis_aligned_joint() {
    let m = oblique();
    assert_eq!(m.dof(), 4);
    // every joint axis has all three components well away from zero (in its joint frame)
    for (i, a) in m.axes.iter().enumerate() {
        assert!(
            a.iter().all(|c| c.abs() > 0.2),
            "axis {i} in its frame: {a:?}"
        );
    }
}

#[test]
fn a_workspace_of_another_model_is_refused() {
    let (a, b) = (gen3(), oblique());
    let mut data_b = Data::new(&b);
    let q = vec![0.0; a.dof()];
    let mut out = vec![0.0; a.dof() * a.dof()];
    let mut g = vec![0.0; a.dof()];
    assert!(mass_matrix(&a, &mut data_b, &q, &mut out).is_err());
    assert!(coriolis_matrix(&a, &mut data_b, &q, &q, &mut out).is_err());
    assert!(gravity(&a, &mut data_b, &q, &mut g).is_err());
    assert!(rnea(&a, &mut data_b, &q, &q, &q, &mut g).is_err());
}

/// A 12-joint chain whose every axis is oblique (no zero component) and whose joint frames
/// are rotated: long enough for the algorithms' long-chain paths (the regressor maps body
/// regressors to base coordinates from the 10th body on).
fn long_oblique_chain() -> Model {
    let n = 12;
    let mut xml = String::from(r#"<robot name="long"><link name="l0"/>"#);
    for i in 1..=n {
        let k = i as f64;
        let (m, c) = (0.5 + 0.1 * k, 0.01 * (k % 3.0) - 0.01);
        xml += &format!(
            r#"<link name="l{i}"><inertial><origin xyz="{c} {} 0.05"/><mass value="{m}"/>
            <inertia ixx="0.02" iyy="0.025" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial></link>
            <joint name="j{i}" type="revolute"><parent link="l{}"/><child link="l{i}"/>
            <origin xyz="0.01 -0.02 0.1" rpy="{} {} {}"/><axis xyz="{} {} {}"/>
            <limit lower="-3" upper="3" effort="30" velocity="2"/></joint>"#,
            -c,
            i - 1,
            0.3 * (k * 0.7).sin(),
            0.4 * (k * 1.3).cos(),
            0.2 * k.sin(),
            0.48,
            if i % 2 == 0 { -0.6 } else { 0.6 },
            0.64,
        );
    }
    xml += "</robot>";
    Model::from_urdf_str(&xml, "l0", &format!("l{n}"), None, &[]).unwrap()
}

fn models_with_random_params(rng: &mut Rng) -> Vec<Model> {
    let mut out = vec![
        gen3(),
        gen3_reduced(GEN3),
        gen3_reduced(GEN3_SEED),
        oblique(),
        long_oblique_chain(),
    ];
    let p = rng.params(4);
    out.push(oblique().with_parameters(&p).unwrap());
    for base in [gen3(), gen3_reduced(GEN3)] {
        let p = rng.params(base.dof());
        out.push(base.with_parameters(&p).unwrap());
    }
    out
}

#[test]
fn urdf_parameters_are_physically_consistent_and_merged() {
    let m = gen3();
    assert_eq!(m.dof(), 7);
    assert_eq!(m.n_bodies(), 7);
    assert_eq!(m.parameters().len(), 70);
    for b in 0..7 {
        assert!(
            is_physically_consistent(&m.parameters()[10 * b..10 * b + 10], 1e-12),
            "body {b}"
        );
    }
    // the last body carries bracelet + end effector (massless) + target (0.1 kg)
    assert!((m.parameters()[60] - (0.5006 + 0.1)).abs() < 1e-12);
    let r = gen3_reduced(GEN3);
    // body 3 (joint_6) carries spherical_wrist_2 + bracelet + target
    assert!((r.parameters()[30] - (0.6781 + 0.5006 + 0.1)).abs() < 1e-12);
    assert!((r.parameters()[0] - 1.3773).abs() < 1e-12);
    assert!((r.parameters()[10] - 2.0 * 1.1636).abs() < 1e-12);
    assert_eq!(
        r.joint_names(),
        &["joint_1", "joint_2", "joint_4", "joint_6"]
    );
    let lim = r.joint_limits();
    assert_eq!(lim[1].upper, 2.41);
    assert_eq!(lim[0].upper, f64::INFINITY);
    assert_eq!(lim[3].effort, 9.0);
}

#[test]
fn regressor_times_parameters_is_rnea_and_slotine_li() {
    let mut rng = Rng(0x1234_5678_9abc_def1);
    for model in models_with_random_params(&mut rng) {
        let n = model.dof();
        let mut data = Data::new(&model);
        for _ in 0..20 {
            let (q, dq, ddq) = (rng.vec(n, 3.0), rng.vec(n, 2.0), rng.vec(n, 4.0));
            let pi = DVector::from_column_slice(model.parameters());
            // Y(q, q̇, q̇, q̈)·π = RNEA(q, q̇, q̈)
            let y = reg(&model, &mut data, &q, &dq, &dq, &ddq);
            assert_vclose(
                &(&y * &pi),
                &inv(&model, &mut data, &q, &dq, &ddq),
                1e-11,
                "Y·π vs RNEA",
            );
            // Y(q, q̇, q̇_r, q̈_r)·π' = Slotine–Li torque for other random parameters π'
            let (dqr, ddqr) = (rng.vec(n, 2.0), rng.vec(n, 4.0));
            let p2 = rng.params(n);
            let y = reg(&model, &mut data, &q, &dq, &dqr, &ddqr);
            let mut tau = vec![0.0; n];
            slotine_li(&model, &mut data, &q, &dq, &dqr, &ddqr, Some(&p2), &mut tau).unwrap();
            let yp = &y * DVector::from_column_slice(&p2);
            assert_vclose(
                &yp,
                &DVector::from_vec(tau.clone()),
                1e-11,
                "Y·π vs slotine_li",
            );
            // … = M q̈_r + C q̇_r + g from the matrix algorithms of the model with π'
            let m2 = model.clone().with_parameters(&p2).unwrap();
            let lhs = mass(&m2, &mut data, &q) * DVector::from_column_slice(&ddqr)
                + cor(&m2, &mut data, &q, &dq) * DVector::from_column_slice(&dqr)
                + grav(&m2, &mut data, &q);
            assert_vclose(&lhs, &DVector::from_vec(tau), 1e-11, "M q̈r + C q̇r + g");
            // Yᵀσ without forming Y
            let sigma = rng.vec(n, 1.0);
            let mut yts = vec![0.0; 10 * n];
            regressor_transpose_mul(&model, &mut data, &q, &dq, &dqr, &ddqr, &sigma, &mut yts)
                .unwrap();
            assert_vclose(
                &DVector::from_vec(yts.clone()),
                &(y.transpose() * DVector::from_vec(sigma.clone())),
                1e-12,
                "Yᵀσ",
            );
            // The fused pass gives both products.
            let (mut tau_f, mut yts_f) = (vec![0.0; n], vec![0.0; 10 * n]);
            slotine_li_and_transpose_mul(
                &model,
                &mut data,
                &q,
                &dq,
                &dqr,
                &ddqr,
                Some(&p2),
                &sigma,
                &mut tau_f,
                &mut yts_f,
            )
            .unwrap();
            assert_vclose(&DVector::from_vec(tau_f), &yp, 1e-11, "fused τ");
            assert_vclose(
                &DVector::from_vec(yts_f),
                &DVector::from_vec(yts),
                1e-12,
                "fused Yᵀσ",
            );
        }
    }
}

#[test]
fn rnea_is_the_lagrangian_of_crba_and_potential() {
    // τ = M q̈ + Ṁ q̇ − ½ ∂(q̇ᵀ M q̇)/∂q + ∂V/∂q, every term by central differences of M and V.
    let mut rng = Rng(77);
    for model in models_with_random_params(&mut rng) {
        let n = model.dof();
        let mut data = Data::new(&model);
        for _ in 0..5 {
            let (q, dq, ddq) = (rng.vec(n, 3.0), rng.vec(n, 2.0), rng.vec(n, 4.0));
            let h = 1e-6;
            let dqv = DVector::from_column_slice(&dq);
            let mdot = (mass(&model, &mut data, &shifted(&q, &dq, h))
                - mass(&model, &mut data, &shifted(&q, &dq, -h)))
                / (2.0 * h);
            let mut grad_ke = DVector::zeros(n);
            let mut grad_v = DVector::zeros(n);
            for k in 0..n {
                let e = unit(n, k);
                let (qp, qm) = (shifted(&q, &e, h), shifted(&q, &e, -h));
                let dm = (mass(&model, &mut data, &qp) - mass(&model, &mut data, &qm)) / (2.0 * h);
                grad_ke[k] = 0.5 * dqv.dot(&(&dm * &dqv));
                grad_v[k] = (potential(&model, &mut data, &qp) - potential(&model, &mut data, &qm))
                    / (2.0 * h);
            }
            let lag = mass(&model, &mut data, &q) * DVector::from_column_slice(&ddq) + &mdot * &dqv
                - grad_ke
                + &grad_v;
            assert_vclose(
                &inv(&model, &mut data, &q, &dq, &ddq),
                &lag,
                1e-7,
                "RNEA vs Lagrangian",
            );
            assert_vclose(&grav(&model, &mut data, &q), &grad_v, 1e-7, "g vs ∂V/∂q");
        }
    }
}

#[test]
fn coriolis_is_christoffel_and_mdot_minus_2c_is_skew() {
    let mut rng = Rng(4242);
    for model in models_with_random_params(&mut rng) {
        let n = model.dof();
        let mut data = Data::new(&model);
        for _ in 0..5 {
            let (q, dq) = (rng.vec(n, 3.0), rng.vec(n, 2.0));
            let h = 1e-6;
            let c = cor(&model, &mut data, &q, &dq);
            // Ṁ from finite differences along q̇
            let mdot = (mass(&model, &mut data, &shifted(&q, &dq, h))
                - mass(&model, &mut data, &shifted(&q, &dq, -h)))
                / (2.0 * h);
            let s = &mdot - &c * 2.0;
            assert_close(
                &(&s + s.transpose()),
                &DMatrix::zeros(n, n),
                1e-7,
                "Ṁ − 2C skew",
            );
            // C from the Christoffel symbols of M (finite differences): the unique symmetric choice
            let dms: Vec<DMatrix<f64>> = (0..n)
                .map(|k| {
                    let e = unit(n, k);
                    (mass(&model, &mut data, &shifted(&q, &e, h))
                        - mass(&model, &mut data, &shifted(&q, &e, -h)))
                        / (2.0 * h)
                })
                .collect();
            let mut cc = DMatrix::zeros(n, n);
            for i in 0..n {
                for j in 0..n {
                    cc[(i, j)] = (0..n)
                        .map(|k| 0.5 * (dms[k][(i, j)] + dms[j][(i, k)] - dms[i][(j, k)]) * dq[k])
                        .sum::<f64>();
                }
            }
            assert_close(&c, &cc, 1e-7, "C vs Christoffel symbols");
            // C(q, x)·y = C(q, y)·x, C(q, 0) = 0, C(q,q̇)q̇ = RNEA(q,q̇,0) − g
            let (x, y) = (rng.vec(n, 1.0), rng.vec(n, 1.0));
            let cxy = cor(&model, &mut data, &q, &x) * DVector::from_column_slice(&y);
            let cyx = cor(&model, &mut data, &q, &y) * DVector::from_column_slice(&x);
            assert_vclose(&cxy, &cyx, 1e-12, "C(q,x)y = C(q,y)x");
            assert_eq!(
                cor(&model, &mut data, &q, &vec![0.0; n]),
                DMatrix::zeros(n, n)
            );
            let bias = inv(&model, &mut data, &q, &dq, &vec![0.0; n]) - grav(&model, &mut data, &q);
            assert_vclose(&(c * DVector::from_column_slice(&dq)), &bias, 1e-12, "C q̇");
        }
    }
}

#[test]
fn mass_matrix_spd_and_forward_dynamics_inverts_rnea() {
    let mut rng = Rng(99);
    for model in models_with_random_params(&mut rng) {
        let n = model.dof();
        let mut data = Data::new(&model);
        for _ in 0..20 {
            let (q, dq, ddq) = (rng.vec(n, 3.0), rng.vec(n, 2.0), rng.vec(n, 4.0));
            let m = mass(&model, &mut data, &q);
            assert_close(&m, &m.transpose(), 1e-15, "M symmetric");
            let eig = m.clone().symmetric_eigen().eigenvalues;
            assert!(eig.min() > 0.0, "M not positive definite: {eig}");
            // M q̈ = RNEA(q, 0, q̈) − g
            let mq = inv(&model, &mut data, &q, &vec![0.0; n], &ddq) - grav(&model, &mut data, &q);
            assert_vclose(
                &(&m * DVector::from_column_slice(&ddq)),
                &mq,
                1e-12,
                "M vs RNEA",
            );
            let tau = inv(&model, &mut data, &q, &dq, &ddq);
            let mut acc = vec![0.0; n];
            forward_dynamics(&model, &mut data, &q, &dq, tau.as_slice(), &mut acc).unwrap();
            assert_vclose(
                &DVector::from_vec(acc),
                &DVector::from_vec(ddq),
                1e-9,
                "FD(RNEA)",
            );
        }
    }
}

#[test]
fn locked_model_is_the_restriction_of_the_full_model() {
    let mut rng = Rng(5);
    let full = gen3();
    let mut df = Data::new(&full);
    let locked = [0.4, -1.1, 2.5];
    let red = Model::from_urdf_str(
        GEN3,
        "base_link",
        "target_link",
        Some(&["joint_1", "joint_2", "joint_4", "joint_6"]),
        &[
            ("joint_7", locked[2]),
            ("joint_3", locked[0]),
            ("joint_5", locked[1]),
        ],
    )
    .unwrap();
    // the locked joints are reported with their values, sorted by name; the full model has none
    let expect: Vec<(String, f64)> = [("joint_3", 0.4), ("joint_5", -1.1), ("joint_7", 2.5)]
        .iter()
        .map(|&(j, v)| (j.to_string(), v))
        .collect();
    assert_eq!(red.locked_joints(), &expect[..]);
    assert!(full.locked_joints().is_empty());
    assert_eq!(
        red.joint_names(),
        ["joint_1", "joint_2", "joint_4", "joint_6"]
    );
    let mut dr = Data::new(&red);
    let act = [0usize, 1, 3, 5];
    for _ in 0..10 {
        let qa = rng.vec(4, 3.0);
        let (dqa, ddqa) = (rng.vec(4, 2.0), rng.vec(4, 3.0));
        let mut q = vec![0.0; 7];
        let (mut dq, mut ddq) = (vec![0.0; 7], vec![0.0; 7]);
        for (k, &i) in act.iter().enumerate() {
            q[i] = qa[k];
            dq[i] = dqa[k];
            ddq[i] = ddqa[k];
        }
        q[2] = locked[0];
        q[4] = locked[1];
        q[6] = locked[2];
        let mf = mass(&full, &mut df, &q);
        let mr = mass(&red, &mut dr, &qa);
        let sub = DMatrix::from_fn(4, 4, |r, c| mf[(act[r], act[c])]);
        assert_close(&mr, &sub, 1e-13, "reduced M");
        let tf = inv(&full, &mut df, &q, &dq, &ddq);
        let tr = inv(&red, &mut dr, &qa, &dqa, &ddqa);
        assert_vclose(
            &tr,
            &DVector::from_fn(4, |r, _| tf[act[r]]),
            1e-12,
            "reduced RNEA",
        );
        let t_full =
            link_pose(&full, &mut df, &q, full.link_index("target_link").unwrap()).unwrap();
        let t_red = link_pose(&red, &mut dr, &qa, red.link_index("target_link").unwrap()).unwrap();
        assert!((t_full.p - t_red.p).norm() < 1e-14 && (t_full.r - t_red.r).norm() < 1e-14);
    }
}

#[test]
fn point_jacobian_matches_finite_differences() {
    let mut rng = Rng(31);
    for model in [gen3(), gen3_reduced(GEN3_SEED)] {
        let n = model.dof();
        let mut data = Data::new(&model);
        let names: Vec<String> = model.links().iter().map(|l| l.name.clone()).collect();
        for name in &names {
            let link = model.link_index(name).unwrap();
            let q = rng.vec(n, 3.0);
            let pt = [
                rng.uniform(-0.1, 0.1),
                rng.uniform(-0.1, 0.1),
                rng.uniform(-0.1, 0.1),
            ];
            let mut j = vec![0.0; 3 * n];
            point_jacobian(&model, &mut data, &q, link, &pt, &mut j).unwrap();
            let pv = Vector3::from(pt);
            let h = 1e-6;
            for k in 0..n {
                let e = unit(n, k);
                let pp = link_pose(&model, &mut data, &shifted(&q, &e, h), link)
                    .unwrap()
                    .apply_point(&pv);
                let pm = link_pose(&model, &mut data, &shifted(&q, &e, -h), link)
                    .unwrap()
                    .apply_point(&pv);
                let fd = (pp - pm) / (2.0 * h);
                for r in 0..3 {
                    assert!((j[r * n + k] - fd[r]).abs() < 1e-8, "{name} J[{r},{k}]");
                }
            }
        }
    }
}

#[test]
fn seed_variant_reduced_fk_is_table2() {
    // closed form of the fact sheet: p = [c1 r, −s1 r, l1 + l2 c2 + l3 c24 + l4 c246] in θ with the
    // seed's abbreviations s24 = sin(θ2 − θ4), s246 = sin(θ2 − θ4 − θ6) (and the p_y sign
    // erratum corrected), with q = (θ1, θ2, −θ4, −θ6)
    let model = gen3_reduced(GEN3_SEED);
    let mut data = Data::new(&model);
    let tip = model.link_index("target_link").unwrap();
    let mut rng = Rng(8);
    let (l1, l2, l3, l4) = (0.285, 0.42, 0.31, 0.36);
    for _ in 0..50 {
        let th = rng.vec(4, 3.0);
        let q = [th[0], th[1], -th[2], -th[3]];
        let p = link_pose(&model, &mut data, &q, tip).unwrap().p;
        let (s24, s246) = ((th[1] - th[2]).sin(), (th[1] - th[2] - th[3]).sin());
        let (c24, c246) = ((th[1] - th[2]).cos(), (th[1] - th[2] - th[3]).cos());
        let r = l2 * th[1].sin() + l3 * s24 + l4 * s246;
        let expect = Vector3::new(
            th[0].cos() * r,
            -th[0].sin() * r,
            l1 + l2 * th[1].cos() + l3 * c24 + l4 * c246,
        );
        assert!((p - expect).norm() < 1e-12, "{p} vs {expect}");
    }
}

#[test]
fn gravity_is_configurable() {
    let model = gen3().with_gravity([0.0, 0.0, 0.0]).unwrap();
    let mut data = Data::new(&model);
    assert_eq!(grav(&model, &mut data, &[0.3; 7]), DVector::zeros(7));
    let m2 = gen3().with_gravity([0.0, 0.0, -19.62]).unwrap();
    let g1 = grav(&gen3(), &mut data, &[0.3; 7]);
    assert_vclose(&grav(&m2, &mut data, &[0.3; 7]), &(g1 * 2.0), 1e-14, "2g");
    assert!(gen3().with_gravity([f64::NAN, 0.0, 0.0]).is_err());
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let model = gen3();
    let mut data = Data::new(&model);
    let mut tau = vec![0.0; 7];
    let z = [0.0; 7];
    assert_eq!(
        rnea(&model, &mut data, &[0.0; 6], &z, &z, &mut tau),
        Err(crate::UvsError::Shape {
            arg: "q",
            expected: 7,
            got: 6
        })
    );
    let mut bad = z;
    bad[3] = f64::NAN;
    assert_eq!(
        rnea(&model, &mut data, &z, &bad, &z, &mut tau),
        Err(crate::UvsError::NonFinite { arg: "dq" })
    );
    assert!(rnea(&model, &mut data, &z, &z, &z, &mut [0.0; 3]).is_err());
    assert!(slotine_li(
        &model,
        &mut data,
        &z,
        &z,
        &z,
        &z,
        Some(&[1.0; 69]),
        &mut tau
    )
    .is_err());
    let mut other = Data::new(&gen3_reduced(GEN3));
    assert!(mass_matrix(&model, &mut other, &z, &mut [0.0; 49]).is_err());
    assert!(link_pose(&model, &mut data, &z, 1000).is_err());
    assert!(model.link_index("nope").is_err());
    let mut y = vec![0.0; 7 * 70];
    assert!(regressor(&model, &mut data, &z, &z, &z, &[f64::INFINITY; 7], &mut y).is_err());
    // construction errors name the culprit
    let e = |r: Result<Model>| r.unwrap_err().to_string();
    assert!(e(Model::from_urdf_str(GEN3, "base_link", "nope", None, &[])).contains("tip_link"));
    assert!(e(Model::from_urdf_str(GEN3, "nope", "target_link", None, &[])).contains("base_link"));
    assert!(e(Model::from_urdf_str(
        GEN3,
        "base_link",
        "target_link",
        Some(&["joint_9"]),
        &[]
    ))
    .contains("joint_9"));
    assert!(e(Model::from_urdf_str(
        GEN3,
        "base_link",
        "target_link",
        Some(&["joint_2", "joint_1"]),
        &[]
    ))
    .contains("order"));
    assert!(e(Model::from_urdf_str(
        GEN3,
        "base_link",
        "target_link",
        Some(&["joint_1"]),
        &[]
    ))
    .contains("neither"));
    assert!(e(Model::from_urdf_str(
        GEN3,
        "base_link",
        "target_link",
        None,
        &[("joint_3", f64::NAN)]
    ))
    .contains("joint_3"));
    assert!(e(Model::from_urdf_str(
        GEN3,
        "base_link",
        "target_link",
        Some(&["joint_1"]),
        &[("joint_1", 0.0)]
    ))
    .contains("also locked"));
    assert!(e(Model::from_urdf_str(
        GEN3,
        "shoulder_link",
        "base_link",
        None,
        &[]
    ))
    .contains("not below"));
    assert!(e(Model::from_urdf_str("<robot", "a", "b", None, &[])).contains("parse"));
    // a branching movable joint is refused unless locked
    let branch = GEN3.replace(
        "</robot>",
        r#"<link name="finger"/><joint name="finger_joint" type="revolute"><parent link="forearm_link"/>
           <child link="finger"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#,
    );
    assert!(e(Model::from_urdf_str(
        &branch,
        "base_link",
        "target_link",
        None,
        &[]
    ))
    .contains("not a serial chain"));
    assert!(Model::from_urdf_str(
        &branch,
        "base_link",
        "target_link",
        None,
        &[("finger_joint", 0.2)]
    )
    .is_ok());
    // tip in the middle of the arm: everything beyond must be locked
    assert!(Model::from_urdf_str(GEN3, "base_link", "forearm_link", None, &[]).is_err());
}

/// A two-link URDF whose `arm` link has the given inertial block and whose joint has `origin`.
fn two_links(inertial: &str, origin: &str) -> String {
    format!(
        r#"<robot name="t">
  <link name="base"/>
  <link name="arm">{inertial}</link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm"/>
    <origin {origin}/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
</robot>"#
    )
}

fn inertial(m: &str, ixx: &str, iyy: &str, izz: &str) -> String {
    format!(
        r#"<inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="{m}"/>
        <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>"#
    )
}

fn load(xml: &str, check: bool) -> Result<Model> {
    Model::from_urdf_str_with(
        xml,
        "base",
        "arm",
        None,
        &[],
        &UrdfOptions {
            check_inertia: check,
        },
    )
}

#[test]
fn urdf_loader_rejects_non_physical_inertia_naming_the_link() {
    let origin = r#"xyz="0 0 0.1" rpy="0 0 0""#;
    // a physical body loads, and its gravity torque is finite
    let ok = two_links(&inertial("1.0", "0.01", "0.02", "0.025"), origin);
    let m = load(&ok, true).unwrap();
    assert_eq!(m.dof(), 1);
    // negative mass: refused even without the inertia check
    let neg = two_links(&inertial("-1.0", "0.01", "0.01", "0.01"), origin);
    for check in [true, false] {
        let e = load(&neg, check).unwrap_err().to_string();
        assert!(
            e.contains("link 'arm'") && e.contains("negative mass"),
            "{e}"
        );
    }
    // not positive semi-definite, triangle inequality broken, inertia without mass
    for (ine, what) in [
        (
            inertial("1.0", "-0.01", "0.02", "0.02"),
            "positive semi-definite",
        ),
        (inertial("1.0", "0.01", "0.01", "0.05"), "triangle"),
        (inertial("0.0", "0.01", "0.01", "0.01"), "without mass"),
    ] {
        let xml = two_links(&ine, origin);
        let e = load(&xml, true).unwrap_err().to_string();
        assert!(e.contains("link 'arm'") && e.contains(what), "{e}");
        assert!(
            e.contains("check_inertia"),
            "the error names the opt-out: {e}"
        );
        // the default constructor checks too
        assert!(Model::from_urdf_str(&xml, "base", "arm", None, &[]).is_err());
        // the explicit opt-out loads it
        assert!(load(&xml, false).is_ok(), "{what}");
    }
    // a point mass (zero inertia) and a massless link without inertia are physical
    assert!(load(&two_links(&inertial("1.0", "0", "0", "0"), origin), true).is_ok());
    assert!(load(&two_links(&inertial("0", "0", "0", "0"), origin), true).is_ok());
    // the fixed base's placeholder inertia never enters the dynamics: not checked (pybullet's
    // iiwa gives its base mass 0 and inertia 0.06), but it must still be finite
    let base_placeholder = ok.replace(
        r#"<link name="base"/>"#,
        r#"<link name="base"><inertial><mass value="0"/><inertia ixx="0.06" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.03"/></inertial></link>"#,
    );
    assert!(load(&base_placeholder, true).is_ok());
    let base_nan = base_placeholder.replace(r#"izz="0.03""#, r#"izz="NaN""#);
    assert!(load(&base_nan, true)
        .unwrap_err()
        .to_string()
        .contains("link 'base'"));
    // the shipped Gen3 URDFs pass the check
    for xml in [GEN3, GEN3_SEED] {
        assert!(Model::from_urdf_str(xml, "base_link", "target_link", None, &[]).is_ok());
    }
}

#[test]
fn urdf_loader_rejects_non_finite_numbers_whatever_the_options() {
    let good = inertial("1.0", "0.01", "0.02", "0.025");
    let cases = [
        (
            two_links(&good, r#"xyz="0 NaN 0.1" rpy="0 0 0""#),
            "joint 'j1': the origin",
        ),
        (
            two_links(&good, r#"xyz="0 0 0.1" rpy="0 inf 0""#),
            "joint 'j1': the origin",
        ),
        (
            two_links(&inertial("NaN", "0.01", "0.02", "0.025"), r#"xyz="0 0 0""#),
            "link 'arm'",
        ),
        (
            two_links(
                &good.replace(r#"xyz="0.1 0 0""#, r#"xyz="nan 0 0""#),
                r#"xyz="0 0 0""#,
            ),
            "link 'arm': the inertial origin",
        ),
    ];
    for (xml, what) in cases {
        for check in [true, false] {
            let e = load(&xml, check).unwrap_err().to_string();
            assert!(e.contains(what) && e.contains("non-finite"), "{e}");
        }
    }
}

#[test]
fn coriolis_two_pass_equals_the_column_by_column_reference() {
    let mut rng = Rng(77);
    for model in models_with_random_params(&mut rng) {
        let n = model.dof();
        let mut data = Data::new(&model);
        for _ in 0..10 {
            let (q, dq) = (rng.vec(n, 3.0), rng.vec(n, 2.0));
            let (mut a, mut b) = (vec![0.0f64; n * n], vec![0.0f64; n * n]);
            coriolis_matrix(&model, &mut data, &q, &dq, &mut a).unwrap();
            super::coriolis_matrix_by_columns(&model, &mut data, &q, &dq, &mut b).unwrap();
            let scale = 1.0 + b.iter().fold(0.0f64, |m, v: &f64| m.max(v.abs()));
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() <= 1e-12 * scale, "{x} vs {y} (n = {n})");
            }
        }
    }
}

/// `link_poses` fills every link's pose, each equal to `link_pose` of that link (oblique axes,
/// links carried by a body and the base's own).
#[test]
fn link_poses_equal_link_pose_of_every_link() {
    let mut rng = Rng(91);
    for model in [oblique(), gen3_reduced(GEN3)] {
        let mut data = Data::new(&model);
        let nl = model.links().len();
        for _ in 0..5 {
            let q = rng.vec(model.dof(), 3.0);
            let mut out = vec![Transform::default(); nl];
            link_poses(&model, &mut data, &q, &mut out).unwrap();
            let mut moved = 0;
            for (i, o) in out.iter().enumerate() {
                let want = link_pose(&model, &mut Data::new(&model), &q, i).unwrap();
                assert_eq!(*o, want, "link {i}");
                moved += usize::from(*o != Transform::default());
            }
            assert!(moved > 0, "no pose set");
        }
        let mut short = vec![Transform::default(); nl - 1];
        assert!(link_poses(&model, &mut data, &vec![0.0; model.dof()], &mut short).is_err());
    }
}

/// A mass matrix that is not positive definite (a negative `izz` loaded with the inertia check
/// off: `M = izz + m·0.1² = −0.04`) is an error of `forward_dynamics`, not a NaN acceleration.
#[test]
fn forward_dynamics_refuses_a_mass_matrix_that_is_not_positive_definite() {
    let origin = r#"xyz="0 0 0.1" rpy="0 0 0""#;
    let bad = load(
        &two_links(&inertial("1.0", "0.01", "0.01", "-0.05"), origin),
        false,
    )
    .unwrap();
    let mut data = Data::new(&bad);
    let mut acc = [0.0];
    let m = mass(&bad, &mut data, &[0.3]);
    assert!((m[(0, 0)] + 0.04).abs() < 1e-12, "{m}");
    assert!(matches!(
        forward_dynamics(&bad, &mut data, &[0.3], &[0.0], &[1.0], &mut acc),
        Err(crate::UvsError::Singular { .. })
    ));
    // the same arm with izz = +0.05: M = 0.06, q̈ = τ/M
    let good = load(
        &two_links(&inertial("1.0", "0.01", "0.01", "0.05"), origin),
        false,
    )
    .unwrap();
    let mut data = Data::new(&good);
    forward_dynamics(&good, &mut data, &[0.3], &[0.0], &[1.2], &mut acc).unwrap();
    assert!((acc[0] - 1.2 / 0.06).abs() < 1e-9, "{}", acc[0]);
}

#[test]
fn link_points_jacobians_equal_point_jacobian_bit_for_bit() {
    let mut rng = Rng(77);
    for model in [gen3(), gen3_reduced(GEN3), oblique()] {
        let n = model.dof();
        let mut data = Data::new(&model);
        let names: Vec<String> = model.links().iter().map(|l| l.name.clone()).collect();
        for name in &names {
            let link = model.link_index(name).unwrap();
            let q = rng.vec(n, 3.0);
            let pts: Vec<[f64; 3]> = (0..4)
                .map(|_| {
                    [
                        rng.uniform(-0.1, 0.1),
                        rng.uniform(-0.1, 0.1),
                        rng.uniform(-0.1, 0.1),
                    ]
                })
                .collect();
            let mut x = vec![Vector3::zeros(); 4];
            let mut jac = vec![nalgebra::SMatrix::<f64, 3, 7>::from_element(9.0); 4];
            link_points_jacobians(&model, &mut data, &q, link, &pts, &mut x, &mut jac).unwrap();
            let pose = link_pose(&model, &mut Data::new(&model), &q, link).unwrap();
            for (i, p) in pts.iter().enumerate() {
                let mut j = vec![0.0; 3 * n];
                point_jacobian(&model, &mut Data::new(&model), &q, link, p, &mut j).unwrap();
                assert_eq!(x[i], pose.apply_point(&Vector3::from(*p)), "{name}");
                for r in 0..3 {
                    for c in 0..7 {
                        let want = if c < n { j[r * n + c] } else { 0.0 };
                        assert_eq!(jac[i][(r, c)].to_bits(), want.to_bits(), "{name} {r} {c}");
                    }
                }
            }
        }
        // Too few columns, a wrong output length and a bad point are errors.
        let q = vec![0.1; n];
        let mut x = vec![Vector3::zeros(); 1];
        let mut small = vec![nalgebra::SMatrix::<f64, 3, 2>::zeros(); 1];
        assert!(
            link_points_jacobians(&model, &mut data, &q, 0, &[[0.0; 3]], &mut x, &mut small)
                .is_err()
        );
        let mut jac = vec![nalgebra::SMatrix::<f64, 3, 7>::zeros(); 2];
        assert!(
            link_points_jacobians(&model, &mut data, &q, 0, &[[0.0; 3]], &mut x, &mut jac).is_err()
        );
        let mut jac = vec![nalgebra::SMatrix::<f64, 3, 7>::zeros(); 1];
        assert!(link_points_jacobians(
            &model,
            &mut data,
            &q,
            0,
            &[[f64::NAN, 0.0, 0.0]],
            &mut x,
            &mut jac
        )
        .is_err());
    }
}

/// The kinematics are reused only for the same model and the same q (bits): one workspace
/// shared by models of equal dof, or called at another q, gives each model's own result.
#[test]
fn reused_kinematics_follow_the_model_and_q() {
    let models = [gen3_reduced(GEN3), gen3_reduced(GEN3_SEED), oblique()];
    let mut shared = Data::new(&models[0]);
    let mut rng = Rng(5);
    for _ in 0..5 {
        let q = rng.vec(4, 3.0);
        let q2: Vec<f64> = q.iter().map(|v| v + 1e-3).collect();
        for qq in [&q, &q2, &q] {
            for m in &models {
                let link = m.link_index(m.tip_link()).unwrap();
                let mut own = Data::new(m);
                let got = link_pose(m, &mut shared, qq, link).unwrap();
                let want = link_pose(m, &mut own, qq, link).unwrap();
                assert_eq!(got.r, want.r);
                assert_eq!(got.p, want.p);
                let (mut a, mut b) = (vec![0.0; 16], vec![0.0; 16]);
                mass_matrix(m, &mut shared, qq, &mut a).unwrap();
                mass_matrix(m, &mut own, qq, &mut b).unwrap();
                assert_eq!(a, b);
            }
        }
    }
    // A clone with other parameters shares the kinematics (same structure).
    let m = &models[0];
    let p2 = rng.params(4);
    let m2 = m.clone().with_parameters(&p2).unwrap();
    let q = rng.vec(4, 1.0);
    let mut t1 = vec![0.0; 4];
    let mut t2 = vec![0.0; 4];
    rnea(m, &mut shared, &q, &q, &q, &mut t1).unwrap();
    rnea(&m2, &mut shared, &q, &q, &q, &mut t2).unwrap();
    let mut t3 = vec![0.0; 4];
    rnea(&m2, &mut Data::new(&m2), &q, &q, &q, &mut t3).unwrap();
    assert_eq!(t2, t3);
}

/// Largest `|a − b|` over `max |b|` (0 when both vanish).
fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let err = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    if err == 0.0 {
        0.0
    } else {
        err / scale
    }
}

/// One model's check of [`SlotineLiKernel`] against the slice-based fused pass and the explicit
/// regressor, on random states, parameters and sign maps; returns the worst relative errors of
/// τ and Yᵀσ (either reference).
fn kernel_against_references<const N: usize>(model: &Model, rng: &mut Rng, draws: usize) -> f64 {
    assert_eq!(model.dof(), N);
    let mut data = Data::new(model);
    let mut worst = 0.0f64;
    for d in 0..draws {
        let mut sign = [1.0; N];
        for s in sign.iter_mut() {
            if rng.next() < 0.5 {
                *s = -1.0;
            }
        }
        let kernel = SlotineLiKernel::<N>::new(model, &sign).unwrap();
        let arr = |v: Vec<f64>| -> [f64; N] { v.try_into().unwrap() };
        let (th, dth) = (arr(rng.vec(N, 3.0)), arr(rng.vec(N, 2.0)));
        let (dthr, ddthr) = (arr(rng.vec(N, 2.0)), arr(rng.vec(N, 4.0)));
        // σ from the law (θ̇ − θ̇_r), or independent, or tiny next to θ̇ (converged tracking)
        let sig: [f64; N] = match d % 3 {
            0 => std::array::from_fn(|i| dth[i] - dthr[i]),
            1 => arr(rng.vec(N, 1.0)),
            _ => arr(rng.vec(N, 1e-6)),
        };
        let p = rng.params(N);
        let (mut tau, mut grad) = ([0.0; N], vec![0.0; 10 * N]);
        kernel
            .torque_and_gradient(&th, &dth, &dthr, &ddthr, &p, &sig, &mut tau, &mut grad)
            .unwrap();
        // With some sin/cos given (each joint in turn, and the first two as the Leite law
        // gives them): bit for bit the same.
        for mask in 0..=N {
            let known: [Option<(f64, f64)>; N] = std::array::from_fn(|i| {
                (i == mask || (mask == N && i < 2)).then(|| crate::sincos::sin_cos(th[i]))
            });
            let (mut tau_k, mut grad_k) = ([0.0; N], vec![0.0; 10 * N]);
            kernel
                .torque_and_gradient_with_sin_cos(
                    &known,
                    &th,
                    &dth,
                    &dthr,
                    &ddthr,
                    &p,
                    &sig,
                    &mut tau_k,
                    &mut grad_k,
                )
                .unwrap();
            assert!(tau_k
                .iter()
                .zip(&tau)
                .all(|(a, b)| a.to_bits() == b.to_bits()));
            assert!(grad_k
                .iter()
                .zip(&grad)
                .all(|(a, b)| a.to_bits() == b.to_bits()));
        }
        // The model's convention: q = sign ∘ θ, τ_θ = sign ∘ τ_q, Y_θᵀσ = Y_qᵀ(sign ∘ σ).
        let to_q = |x: &[f64; N]| -> Vec<f64> { (0..N).map(|i| sign[i] * x[i]).collect() };
        let (q, dq, dqr, ddqr, sq) = (to_q(&th), to_q(&dth), to_q(&dthr), to_q(&ddthr), to_q(&sig));
        let (mut tau_q, mut grad_old) = (vec![0.0; N], vec![0.0; 10 * N]);
        slotine_li_and_transpose_mul(
            model,
            &mut data,
            &q,
            &dq,
            &dqr,
            &ddqr,
            Some(&p),
            &sq,
            &mut tau_q,
            &mut grad_old,
        )
        .unwrap();
        let tau_old: Vec<f64> = (0..N).map(|i| sign[i] * tau_q[i]).collect();
        let y = reg(model, &mut data, &q, &dq, &dqr, &ddqr);
        let tau_y: Vec<f64> = (&y * DVector::from_column_slice(&p))
            .iter()
            .enumerate()
            .map(|(i, t)| sign[i] * t)
            .collect();
        let grad_y: Vec<f64> = (y.transpose() * DVector::from_vec(sq))
            .iter()
            .copied()
            .collect();
        for (what, got, want) in [
            ("τ vs fused pass", &tau[..], &tau_old[..]),
            ("τ vs explicit Y·π", &tau[..], &tau_y[..]),
            ("Yᵀσ vs fused pass", &grad[..], &grad_old[..]),
            ("Yᵀσ vs explicit Yᵀσ", &grad[..], &grad_y[..]),
        ] {
            let e = rel_err(got, want);
            assert!(
                e <= 1e-12,
                "{what} (draw {d}, sign {sign:?}): relative error {e:e}\n{got:?}\n{want:?}"
            );
            worst = worst.max(e);
        }
    }
    worst
}

/// The fixed-size kernel gives the products of the slice-based fused pass and of the explicit
/// regressor (`S Y_q(Sθ, …) π` and `Y_qᵀ(Sσ)`) to 1e-12 relative, on the Gen3 (7 and 4 joints),
/// the seed variant and the oblique arm (no axis-aligned joint), URDF and random parameters,
/// random sign maps, and σ of the law, independent or 10⁻⁶ of θ̇.
#[test]
fn slotine_li_kernel_equals_the_fused_pass_and_the_explicit_regressor() {
    // The Gen3's axes are all z (signs folded in: ±z), the oblique arm's are not: the tests
    // below run both the axis-specialised and the general passes.
    let sign = [1.0, -1.0, 1.0, -1.0];
    assert!(SlotineLiKernel::<4>::new(&gen3_reduced(GEN3), &sign)
        .unwrap()
        .axis_specialised());
    assert!(SlotineLiKernel::<7>::new(&gen3(), &[1.0; 7])
        .unwrap()
        .axis_specialised());
    assert!(!SlotineLiKernel::<4>::new(&oblique(), &sign)
        .unwrap()
        .axis_specialised());
    // The Gen3's tree rotations are rotations about x (twists 0, ±π/2, π): the DH path.
    assert!(SlotineLiKernel::<4>::new(&gen3_reduced(GEN3), &sign)
        .unwrap()
        .dh_specialised());
    assert!(SlotineLiKernel::<7>::new(&gen3(), &[1.0; 7])
        .unwrap()
        .dh_specialised());
    let mut rng = Rng(0x0bad_cafe_1234_5678);
    let mut worst = 0.0f64;
    for model in models_with_random_params(&mut rng) {
        worst = worst.max(match model.dof() {
            4 => kernel_against_references::<4>(&model, &mut rng, 60),
            7 => kernel_against_references::<7>(&model, &mut rng, 60),
            12 => kernel_against_references::<12>(&model, &mut rng, 20),
            n => panic!("unexpected dof {n}"),
        });
    }
    eprintln!("SlotineLiKernel: worst relative error {worst:e}");
}

/// With `σ = q̇ − q̇_r` (as the Slotine–Li laws form it) the kernel takes `w_i = v_i − v_{r,i}`
/// instead of the fourth forward recursion: the same `τ` bit for bit (w does not enter it) and
/// the same `Yᵀσ` to ≤ 1e-12 relative, on the Gen3 chains (±z path) and the oblique arm
/// (general path); `sigma_is_velocity_error` picks the path only for that σ.
#[test]
fn slotine_li_kernel_takes_w_from_the_velocities_only_for_the_velocity_error() {
    let mut rng = Rng(0x0770_fa11_5eed);
    let sign = [1.0, -1.0, 1.0, -1.0];
    for model in [gen3_reduced(GEN3), oblique()] {
        let kernel = SlotineLiKernel::<4>::new(&model, &sign).unwrap();
        let p = model.parameters().to_vec();
        let mut worst = 0.0f64;
        for _ in 0..200 {
            let v = |r: &mut Rng, s: f64| -> [f64; 4] { r.vec(4, s).try_into().unwrap() };
            let (q, dq, dqr, ddqr) = (
                v(&mut rng, 3.0),
                v(&mut rng, 2.0),
                v(&mut rng, 2.0),
                v(&mut rng, 4.0),
            );
            let sig: [f64; 4] = std::array::from_fn(|i| dq[i] - dqr[i]);
            assert!(SlotineLiKernel::<4>::sigma_is_velocity_error(
                &dq, &dqr, &sig
            ));
            let mut other = sig;
            other[3] = f64::from_bits(other[3].to_bits() + 1);
            assert!(!SlotineLiKernel::<4>::sigma_is_velocity_error(
                &dq, &dqr, &other
            ));
            let (mut t1, mut g1) = ([0.0; 4], vec![0.0; 40]);
            let (mut t0, mut g0) = ([0.0; 4], vec![0.0; 40]);
            let dh = kernel.dh_specialised();
            kernel.torque_and_gradient_forced(
                true, dh, &q, &dq, &dqr, &ddqr, &p, &sig, &mut t1, &mut g1,
            );
            kernel.torque_and_gradient_forced(
                false, dh, &q, &dq, &dqr, &ddqr, &p, &sig, &mut t0, &mut g0,
            );
            assert_eq!(t1, t0);
            worst = worst.max(rel_err(&g1, &g0));
            // The public entry takes the W path here: its result is the forced one.
            let (mut t, mut g) = ([0.0; 4], vec![0.0; 40]);
            kernel
                .torque_and_gradient(&q, &dq, &dqr, &ddqr, &p, &sig, &mut t, &mut g)
                .unwrap();
            assert_eq!((t, &g), (t1, &g1));
        }
        eprintln!("w from v: worst relative {worst:e}");
        assert!(worst <= 1e-12, "{worst:e}");
    }
}

/// The DH path (joint rotations applied as `Rx(α) Rz(q)`) gives the assembled matrices' `τ` and
/// `Yᵀσ` to ≤ 1e-13 relative on the Gen3 chains (4 and 7 joints, with and without a sign map),
/// both `W` choices; a tree rotation that is not about x (the oblique arm, and a Gen3 whose
/// first twist is perturbed by one ulp off the x-rotation form) turns the DH path off.
#[test]
fn slotine_li_kernel_dh_path_equals_the_matrix_path() {
    fn run<const N: usize>(model: &Model, sign: &[f64; N], rng: &mut Rng) -> f64 {
        let kernel = SlotineLiKernel::<N>::new(model, sign).unwrap();
        assert!(kernel.dh_specialised());
        let p: Vec<f64> = model
            .parameters()
            .iter()
            .map(|x| x * (1.0 + 0.3 * rng.uniform(-1.0, 1.0)))
            .collect();
        let mut worst = 0.0f64;
        for k in 0..200 {
            let v = |r: &mut Rng, s: f64| -> [f64; N] { r.vec(N, s).try_into().unwrap() };
            let (q, dq, dqr, ddqr) = (v(rng, 3.0), v(rng, 2.0), v(rng, 2.0), v(rng, 4.0));
            let sig: [f64; N] = std::array::from_fn(|i| dq[i] - dqr[i]);
            let w_from_v = k % 2 == 0;
            let (mut t1, mut g1) = ([0.0; N], vec![0.0; 10 * N]);
            let (mut t0, mut g0) = ([0.0; N], vec![0.0; 10 * N]);
            kernel.torque_and_gradient_forced(
                w_from_v, true, &q, &dq, &dqr, &ddqr, &p, &sig, &mut t1, &mut g1,
            );
            kernel.torque_and_gradient_forced(
                w_from_v, false, &q, &dq, &dqr, &ddqr, &p, &sig, &mut t0, &mut g0,
            );
            worst = worst.max(rel_err(&t1, &t0)).max(rel_err(&g1, &g0));
        }
        worst
    }
    let mut rng = Rng(0xd4_7a15);
    let w4 = run::<4>(&gen3_reduced(GEN3), &[1.0, -1.0, 1.0, -1.0], &mut rng);
    let w4s = run::<4>(&gen3_reduced(GEN3), &[1.0; 4], &mut rng);
    let w7 = run::<7>(&gen3(), &[1.0; 7], &mut rng);
    eprintln!("DH path vs matrices: worst relative {w4:e} {w4s:e} {w7:e}");
    assert!(w4.max(w4s).max(w7) <= 1e-13, "{w4:e} {w4s:e} {w7:e}");
    assert!(!SlotineLiKernel::<4>::new(&oblique(), &[1.0; 4])
        .unwrap()
        .dh_specialised());
    let mut m = gen3_reduced(GEN3);
    let r = &mut m.x_tree[0].r;
    r[(1, 2)] = f64::from_bits(r[(1, 2)].to_bits() + 1);
    assert!(!SlotineLiKernel::<4>::new(&m, &[1.0; 4])
        .unwrap()
        .dh_specialised());
}

/// The kernel refuses what the slice-based pass refuses, with the same error, and writes
/// nothing then.
#[test]
fn slotine_li_kernel_errors_are_those_of_the_fused_pass() {
    let model = oblique();
    let mut data = Data::new(&model);
    let kernel = SlotineLiKernel::<4>::new(&model, &[1.0; 4]).unwrap();
    assert!(SlotineLiKernel::<3>::new(&model, &[1.0; 3]).is_err());
    assert!(SlotineLiKernel::<4>::new(&model, &[1.0, 0.5, 1.0, 1.0]).is_err());
    let p = model.parameters().to_vec();
    let ok = [0.1, -0.2, 0.3, 0.4];
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for which in 0..6 {
            let mut xs = [ok; 5];
            let mut pp = p.clone();
            if which < 5 {
                xs[which][2] = bad;
            } else {
                pp[17] = bad;
            }
            let (mut tau, mut grad) = ([7.0; 4], vec![7.0; 40]);
            let got = kernel
                .torque_and_gradient(
                    &xs[0], &xs[1], &xs[2], &xs[3], &pp, &xs[4], &mut tau, &mut grad,
                )
                .unwrap_err();
            let (mut t2, mut g2) = (vec![0.0; 4], vec![0.0; 40]);
            let want = slotine_li_and_transpose_mul(
                &model,
                &mut data,
                &xs[0],
                &xs[1],
                &xs[2],
                &xs[3],
                Some(&pp),
                &xs[4],
                &mut t2,
                &mut g2,
            )
            .unwrap_err();
            assert_eq!(got, want, "input {which} = {bad}");
            assert_eq!(tau, [7.0; 4]);
            assert!(grad.iter().all(|g| *g == 7.0));
        }
    }
    let (mut tau, mut grad) = ([0.0; 4], vec![0.0; 39]);
    assert!(kernel
        .torque_and_gradient(&ok, &ok, &ok, &ok, &p, &ok, &mut tau, &mut grad)
        .is_err());
    let mut grad = vec![0.0; 40];
    assert!(kernel
        .torque_and_gradient(&ok, &ok, &ok, &ok, &p[..39], &ok, &mut tau, &mut grad)
        .is_err());
    // Every wrong length of either slice, short or long (among them N, 10 + N, 10N ± 1), is
    // a shape error that names it, and writes nothing.
    let long = vec![0.01; 60];
    for n in [0, 1, 4, 9, 10, 14, 39, 41, 44, 60] {
        let (mut tau, mut grad) = ([7.0; 4], vec![7.0; 40]);
        let got =
            kernel.torque_and_gradient(&ok, &ok, &ok, &ok, &long[..n], &ok, &mut tau, &mut grad);
        assert!(
            matches!(got, Err(crate::UvsError::Shape { arg: "params", .. })),
            "params {n}: {got:?}"
        );
        assert_eq!(tau, [7.0; 4]);
        let mut grad = vec![7.0; n];
        let got = kernel.torque_and_gradient(&ok, &ok, &ok, &ok, &p, &ok, &mut tau, &mut grad);
        assert!(
            matches!(got, Err(crate::UvsError::Shape { arg: "out", .. })),
            "grad {n}: {got:?}"
        );
        assert!(grad.iter().all(|g| *g == 7.0) && tau == [7.0; 4]);
    }
}

/// [`ChainKernel`] (the run-time dof dispatch the point-feature laws use) equals the slice-based
/// fused pass on Gen3 chains of 1 to 7 active joints and the oblique arm, and declines (writing
/// nothing) a joint-space slice of another length.
#[test]
fn chain_kernel_equals_the_fused_pass_for_every_dof() {
    let names = [
        "joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6", "joint_7",
    ];
    let mut rng = Rng(0x5eed_0fc4_a17e_5701);
    let mut models = vec![oblique()];
    for n in 1..=7 {
        let locked: Vec<(&str, f64)> = names[n..].iter().map(|j| (*j, 0.3)).collect();
        models.push(
            Model::from_urdf_str(GEN3, "base_link", "target_link", Some(&names[..n]), &locked)
                .unwrap(),
        );
    }
    for model in models {
        let n = model.dof();
        let kernel = ChainKernel::new(&model).unwrap().unwrap();
        let mut data = Data::new(&model);
        for _ in 0..20 {
            let (q, dq, dqr, ddqr, sig) = (
                rng.vec(n, 3.0),
                rng.vec(n, 2.0),
                rng.vec(n, 2.0),
                rng.vec(n, 4.0),
                rng.vec(n, 1.0),
            );
            let p = rng.params(n);
            let (mut tau, mut grad) = (vec![0.0; n], vec![0.0; 10 * n]);
            kernel
                .torque_and_gradient(&q, &dq, &dqr, &ddqr, &p, &sig, &mut tau, &mut grad)
                .unwrap()
                .unwrap();
            let (mut tau_o, mut grad_o) = (vec![0.0; n], vec![0.0; 10 * n]);
            slotine_li_and_transpose_mul(
                &model,
                &mut data,
                &q,
                &dq,
                &dqr,
                &ddqr,
                Some(&p),
                &sig,
                &mut tau_o,
                &mut grad_o,
            )
            .unwrap();
            assert!(rel_err(&tau, &tau_o) <= 1e-12, "dof {n}: τ");
            assert!(rel_err(&grad, &grad_o) <= 1e-12, "dof {n}: Yᵀσ");
            // On the workspace's joint rotations (the pass above left its kinematics at q):
            // the same products without the kernel's own sin/cos.
            let rot = super::cached_joint_transforms(&model, &data, &q).expect("kinematics at q");
            let (mut tau_r, mut grad_r) = (vec![0.0; n], vec![0.0; 10 * n]);
            kernel
                .torque_and_gradient_with_rotations(
                    rot,
                    &q,
                    &dq,
                    &dqr,
                    &ddqr,
                    &p,
                    &sig,
                    &mut tau_r,
                    &mut grad_r,
                )
                .unwrap()
                .unwrap();
            assert!(rel_err(&tau_r, &tau_o) <= 1e-12, "dof {n}: τ, rotations");
            assert!(
                rel_err(&grad_r, &grad_o) <= 1e-12,
                "dof {n}: Yᵀσ, rotations"
            );
            assert!(
                rel_err(&tau_r, &tau) <= 1e-12,
                "dof {n}: τ, rotations vs sin/cos"
            );
            assert!(
                rel_err(&grad_r, &grad) <= 1e-12,
                "dof {n}: Yᵀσ, rotations vs sin/cos"
            );
            // Another q (one ulp off), another model, or a wrong rotation count: not reused.
            let mut q2 = q.clone();
            q2[n - 1] = f64::from_bits(q2[n - 1].to_bits() + 1);
            assert!(super::cached_joint_transforms(&model, &data, &q2).is_none());
            assert!(super::cached_joint_transforms(&oblique(), &data, &q).is_none());
            assert!(kernel
                .torque_and_gradient_with_rotations(
                    &rot[..n - 1],
                    &q,
                    &dq,
                    &dqr,
                    &ddqr,
                    &p,
                    &sig,
                    &mut tau_r,
                    &mut grad_r,
                )
                .is_none());
        }
        let long = vec![0.0; n + 1];
        let (mut tau, mut grad) = (vec![5.0; n], vec![5.0; 10 * n]);
        let z = vec![0.0; n];
        let p = model.parameters().to_vec();
        assert!(kernel
            .torque_and_gradient(&long, &z, &z, &z, &p, &z, &mut tau, &mut grad)
            .is_none());
        assert!(kernel
            .torque_and_gradient(&z, &z, &z, &z, &p, &long, &mut tau, &mut grad)
            .is_none());
        assert!(tau.iter().chain(&grad).all(|x| *x == 5.0));
    }
}

/// Equal as `f64` and with the same bits, except that a zero may have either sign (what the
/// axis-specialised paths promise).
fn same_up_to_zero_sign(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a == 0.0 && b == 0.0)
}

/// The kinematics' `±z` path ([`algorithms::z_joint_rotation`], taken when
/// [`algorithms::z_axis`] holds): every joint of the Gen3 models takes it and no joint of the
/// oblique arms does (a mutant of the axis test would give the same values, so the path is
/// asserted); on the Gen3 models the joint rotations and the base-frame poses of
/// `forward_kinematics` equal the general path `R_t · axis_rotation(a, q)` (composed the same
/// way) bit for bit up to the sign of a zero, for 200 random configurations each (angles up to
/// ±4π, and the exact angles 0, ±π/2, ±π); on the oblique arms they are the general path itself,
/// bit for bit.
#[test]
#[allow(clippy::needless_range_loop)] // q, axes, x_tree and the workspace in parallel
fn z_axis_kinematics_equal_the_general_path() {
    let zs = [gen3(), gen3_reduced(GEN3), gen3_reduced(GEN3_SEED)];
    let obl = [oblique(), long_oblique_chain()];
    for m in &zs {
        assert!(m.axes.iter().all(|a| z_axis(a).is_some()), "{:?}", m.axes);
    }
    for m in &obl {
        assert!(m.axes.iter().all(|a| z_axis(a).is_none()), "{:?}", m.axes);
    }
    assert_eq!(z_axis(&Vector3::new(0.0, 0.0, -1.0)), Some(-1.0));
    assert_eq!(z_axis(&Vector3::new(0.0, 0.0, 1.0)), Some(1.0));
    assert_eq!(z_axis(&Vector3::new(0.0, 1e-300, 1.0)), None);
    assert_eq!(z_axis(&Vector3::new(1.0, 0.0, 0.0)), None);
    let mut rng = Rng(0x5eed_2a15);
    let special = [
        0.0,
        std::f64::consts::FRAC_PI_2,
        -std::f64::consts::FRAC_PI_2,
        std::f64::consts::PI,
        -std::f64::consts::PI,
    ];
    for (mi, m) in zs.iter().chain(obl.iter()).enumerate() {
        let z = mi < zs.len();
        let n = m.dof();
        let mut data = Data::new(m);
        for t in 0..205 {
            let q: Vec<f64> = if t < special.len() {
                vec![special[t]; n]
            } else {
                rng.vec(n, 4.0 * std::f64::consts::PI)
            };
            forward_kinematics(m, &mut data, &q).unwrap();
            let mut world = Transform::IDENTITY;
            for i in 0..n {
                let xt = &m.x_tree[i];
                let r = xt.r * axis_rotation(&m.axes[i], q[i]);
                if let Some(az) = z_axis(&m.axes[i]) {
                    let rz = z_joint_rotation(&xt.r, az, q[i]);
                    assert!(r
                        .iter()
                        .zip(rz.iter())
                        .all(|(a, b)| same_up_to_zero_sign(*a, *b)));
                }
                let x = Transform { r, p: xt.p };
                world = if i == 0 { x } else { world.compose(&x) };
                let pairs = [(&data.xrel[i].r, &x.r), (&data.xworld[i].r, &world.r)];
                for (got, want) in pairs {
                    for (a, b) in got.iter().zip(want.iter()) {
                        if z {
                            assert!(
                                same_up_to_zero_sign(*a, *b),
                                "model {mi} body {i}: {a} vs {b}"
                            );
                        } else {
                            assert_eq!(a.to_bits(), b.to_bits(), "model {mi} body {i}");
                        }
                    }
                }
                for (a, b) in data.xworld[i].p.iter().zip(world.p.iter()) {
                    assert!(
                        same_up_to_zero_sign(*a, *b),
                        "model {mi} body {i}: {a} vs {b}"
                    );
                }
            }
        }
    }
}
