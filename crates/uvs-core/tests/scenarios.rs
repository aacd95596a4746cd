//! The built-in scenarios (python/uvs/scenarios) in closed loop on the Rust plant: the
//! controllers issue's acceptance runs.

use std::path::PathBuf;
use uvs_core::sim::runner::{run, RunOutput};
use uvs_core::sim::scenario::Scenario;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn load(name: &str) -> (Scenario, String) {
    let text =
        std::fs::read_to_string(root().join(format!("python/uvs/scenarios/{name}.toml"))).unwrap();
    let s = Scenario::from_toml(&text).unwrap();
    let file = match s.robot.urdf_name() {
        "gen3-seed" => "gen3_seed.urdf",
        "arm3" => "arm3.urdf",
        "arm3-paper" => "arm3_paper.urdf",
        _ => "gen3.urdf",
    };
    let urdf = std::fs::read_to_string(root().join("python/uvs/robots/data").join(file)).unwrap();
    (s, urdf)
}

fn run_named(name: &str) -> RunOutput {
    let (s, urdf) = load(name);
    let out = run(&s, &urdf, None).unwrap();
    eprintln!("{name}: {:?}", out.metrics);
    out
}

/// `leite-translation` with the printed Table 1 law and the gains it had before the robust law
/// became the default (absolute gains tuned to this camera, pitch held at 0).
fn printed_leite() -> (Scenario, String) {
    let (mut s, urdf) = load("leite-translation");
    let c = &mut s.controller;
    let printed = toml::toml! {
        law = "printed"
        k_xy = 3.0
        k_a = 3.0
        k_o = 10.0
        gamma_perp = 0.1
        gamma_z = 2e-9
        gamma_d = 0.01
        k_d = [20.0, 20.0, 10.0, 2.0]
        ref_filter_tau = 0.01
        pinv_eps = 1.0
        pinv_lambda_max = 0.5
        pitch_gain = 2.0
        pitch_d = 0.0
        sample_timeout = 0.1
    };
    for (k, v) in printed {
        c.insert(k, v);
    }
    (s, urdf)
}

#[test]
fn leite_translation_tracks_with_unknown_camera_and_dynamics() {
    let (s, _) = load("leite-translation");
    assert!(s.estimates.camera_error >= 0.3 && s.estimates.dynamics_error >= 0.3);
    assert!(s.estimates.camera_rotation_deg.abs() >= 10.0);
    let m = run_named("leite-translation").metrics;
    assert!(m.rms_px_last < 0.5, "rms {}", m.rms_px_last);
    assert!(
        m.area_err_rel_last < 0.01,
        "area error {}",
        m.area_err_rel_last
    );
    assert!(m.torque_within_limits && m.max_abs_torque <= 39.0);
    assert_eq!(m.frames_not_visible, 0);
}

/// The robust Leite law (the default) on `leite-translation` for its whole 40 s: tracks, and
/// its joint-limit task (R10) keeps every joint inside its URDF limits (the printed law drives
/// joint_6 to −2.53 rad, past −2.23, from t = 24.7 s).
#[test]
fn leite_translation_stays_within_joint_limits() {
    let out = run_named("leite-translation");
    let m = &out.metrics;
    assert!(m.rms_px_last < 0.5, "rms {}", m.rms_px_last);
    assert!(m.torque_within_limits);
    let q = out.channel("q").unwrap();
    // URDF limits of joint_1 (continuous), joint_2, joint_4, joint_6.
    let lim = [f64::INFINITY, 2.41, 2.66, 2.23];
    for row in q.data.chunks(4) {
        for (v, l) in row.iter().zip(lim) {
            assert!(v.abs() < l, "joint at {v} (limit {l})");
        }
    }
    // The printed law with the same scenario leaves the limits (what R10 fixes).
    let (mut s, urdf) = printed_leite();
    s.safety.joint_limit_shield = false;
    let p = run(&s, &urdf, None).unwrap();
    let q6_min = p
        .channel("q")
        .unwrap()
        .data
        .chunks(4)
        .map(|r| r[3])
        .fold(f64::INFINITY, f64::min);
    assert!(q6_min < -2.23, "printed law: min q6 {q6_min}");
}

#[test]
fn wang_liu_circle_tracks_and_beats_the_miscalibrated_baseline() {
    let wl = run_named("wang-liu-circle");
    let m = &wl.metrics;
    assert!(m.rms_px_last < 0.5, "rms {}", m.rms_px_last);
    assert!(m.torque_within_limits);
    let base = run_named("ibvs-baseline").metrics;
    let (s, _) = load("ibvs-baseline");
    assert!(s.estimates.focal_error.abs() >= 0.2);
    assert!(
        base.rms_px_last > 2.0 * m.rms_px_last,
        "baseline {} vs adaptive {}",
        base.rms_px_last,
        m.rms_px_last
    );
    // V of eq. (38) (true H(q), Δθ in the filter's metric, Δφ), sampled once a second, on the
    // Gen3 plant. The robust law drops the ẏ regressor that cancels the cross term
    // `ΔθᵀŶĥ` of V̇ (R3), so V is bounded rather than monotone: it must fall by a tenth
    // overall and never climb more than 0.5 % of V(0) above its running minimum (measured
    // with the offset prior R9a: +0.11 % between 13 and 22 s; before it: monotone).
    let v = &wl.channel("lyapunov").unwrap().data;
    let per_s = v.iter().copied().step_by(100).collect::<Vec<_>>();
    let v0 = per_s[0];
    let mut lowest = v0;
    for &x in &per_s {
        assert!(x <= lowest + 5e-3 * v0, "V(38) climbed: {per_s:?}");
        lowest = lowest.min(x);
    }
    assert!(
        *per_s.last().unwrap() < 0.9 * v0,
        "V(38) did not fall: {per_s:?}"
    );
    // One point does not identify M (eq. 48 needs seven non-coplanar positions): the estimate
    // must stay bounded, not converge. Identification with k = 4 is tested in wang_liu::sim_tests.
    let e = wl.channel("estimate_error").unwrap();
    let worst = e.data.iter().cloned().fold(0.0, f64::max);
    assert!(worst < 1.5 * e.data[0], "{} -> max {}", e.data[0], worst);
}

#[test]
fn leite_translation_stops_joint_6_at_its_limit() {
    // The printed law (the robust default keeps joint_6 inside, see
    // leite_translation_stays_within_joint_limits).
    let (mut s, urdf) = printed_leite();
    s.safety.joint_limit_shield = false;
    let out = run(&s, &urdf, None).unwrap();
    let q = &out.channel("q").unwrap().data;
    let j6 = q
        .iter()
        .skip(3)
        .step_by(4)
        .cloned()
        .fold(f64::INFINITY, f64::min);
    // it reaches the limit (it used to go to -2.53 rad) and passes it by one step's travel at most
    assert!(j6 < -2.2 && j6 > -2.23 - 0.01, "joint_6 down to {j6}");
    let m = &out.metrics;
    assert!(m.min_joint_margin < 0.0 && !m.joints_within_limits && !m.success);
    assert!(
        m.failure_reason.contains("joint_6 left its limits"),
        "{}",
        m.failure_reason
    );
}

#[test]
fn scenario_files_round_trip() {
    for name in ["leite-translation", "wang-liu-circle", "ibvs-baseline"] {
        let (s, _) = load(name);
        assert_eq!(Scenario::from_toml(&s.to_toml().unwrap()).unwrap(), s);
    }
    let (mut s, _) = load("leite-translation");
    s.dt = 0.0;
    assert!(s.validate().is_err());
    assert!(Scenario::from_toml("name = 3").is_err());
}

/// The servo-interface refactor (one `Servo` trait, the registry, arms of any size) changed no
/// number: the built-in scenarios reproduce the metrics of the code before it (rms to 1e-6 px;
/// values recorded on the earlier main with `uvs.run_rust(name)`, before the safety layer, which
/// is therefore off here). leite-translation is left out since the Rust plant gained joint
/// limits: its run reached joint_6 = -2.53 rad, beyond the limit the plant now enforces (rms
/// 0.26737021979547637 px, max |τ| 17.069100697051482 N·m without limits). `wang-liu-circle` was
/// recorded with `law = "printed"`, K4 = 100, no null-space task and image trackers of ξ = 0.7
/// started from finite differences (`tracker_start = "differences"`, the only start then), so it
/// is pinned with those;
/// the robust default has its own value below.
#[test]
fn builtin_metrics_match_the_pre_refactor_values() {
    for (name, law, rms, max_tau) in [
        (
            "wang-liu-circle",
            Some("printed"),
            0.4094885578169324,
            12.816800006549002,
        ),
        // The robust law, the scenario's default since issue 11 (information-filter camera
        // adaptation, docs/theory.md R9, and K4 = 10): recorded when it became the default.
        // (The Γ-gradient robust law with K4 = 100 gave 2.337769513270726 px here; the filter
        // with the plain Γ prior of 100 first-frame informations 0.43073752090950873 px; since
        // issue 10 the offset prior R9a and 10 first-frame informations, 0.3180926674890669 px
        // and max |τ| 13.918940977812582; then the integral action R11, λ_i = 8, 0.030231645813934924
        // px and 13.926619606858578; then issue 10's tracker start from rest with ξ = 0.9 (R12),
        // 0.030444503336073053 px and 13.9272543400971; since then the posture task towards q0.)
        (
            "wang-liu-circle",
            None,
            0.029937390247542203,
            14.415894371995327,
        ),
        (
            "ibvs-baseline",
            None,
            0.9592766823415316,
            14.268574543865833,
        ),
        // Leite–Lizarralde: the printed Table 1 law with its pre-issue-10 gains
        // (`printed_leite`), and the robust law, the default since issue 10 (recorded when it
        // became the default; it keeps the joints inside their limits, so the plant's joint
        // limits do not touch it).
        // The printed law's 0.26737021979547637 px (max |τ| 17.069100697051482) was recorded on a
        // plant without joint limits; with joint_6 stopped at its limit it ended at
        // 14.813948164100905 px. That run (joint_6 on its limit, torques on the 39 N·m
        // saturation) is chaotic in the rounding of the torque law: multiplying the old
        // slice-based Slotine–Li torque by 1 + ε (one ulp) gave 36.30247634743915 px. The
        // fixed-size kernel (`dynamics::SlotineLiKernel`, equal to the old pass to 4.5e-15
        // relative) gave 41.585656855726846 px. Issue 13 round 4 computes the kernel's block of
        // Yᵀσ in a reduced form (`dynamics::fused::gradient_block`: the same products to
        // rounding, ≤ 1e-12 relative against the explicit regressor); the adaptation's rounding
        // moves this chaotic run to 51.14996904342883 px. Issue 13 round 5 takes every sine and
        // cosine of the 1 kHz path (§1.1's, the trajectory's, the kernel's and the plant's
        // joint rotations) from the `libm` crate (`uvs_core::sincos`, within 1 ulp of the
        // system libm's) and θ4, θ6's from the abbreviations (`Trig::joint_sin_cos`), and the
        // kernel forms Yᵀσ's `w_i` as `v_i − v_{r,i}` (σ = q̇ − q̇_r): the rounding of the
        // kinematics, the plant and the adaptation moves, and this run with it (29.96, 31.43,
        // 29.86 px after each of the three changes), to 31.01917150667317 px. Issue 13 round 7
        // takes the translation trajectory's `sin ωt`, `1 − cos ωt` from the half angle
        // (`sim::trajectory::Translation::at`, one `sin_cos`; equal to the full-angle forms to
        // 1e-12 relative): the desired features' rounding moves this run to the value pinned
        // here. The robust pin below is unchanged (to 1e-6).
        ("leite-translation/printed", None, 39.57793774599104, 39.0),
        // The robust law with the integral action R13 (integral_ratio = 1); 0.1762053236341818 px
        // before it. With the per-joint velocity bound R14 and the velocity damper R15
        // (velocity_ratio = 0.4, damper_gain = 1): 0.1064 px and max |τ| 31.9 N·m (was
        // 0.10952853112838477 px at the 39 N·m saturation). With R8's minimum-jerk transition
        // (was an exponential): 0.1064110 px, max |τ| 31.868 N·m (was 0.1064040, 31.860).
        // With the projective camera model R17 and R3's eps_rel = 0.005: 0.0225 px, max |τ|
        // 27.4 N·m (largest relative area error over the last 20 %: 0.08 %, was 0.4 %).
        (
            "leite-translation",
            None,
            0.022534186545752805,
            27.378572082963004,
        ),
    ] {
        let (mut s, urdf) = if name == "leite-translation/printed" {
            printed_leite()
        } else {
            load(name)
        };
        if let Some(law) = law {
            // The printed pin predates the robust default and its K4 = 10.
            let text = s
                .to_toml()
                .unwrap()
                .replace("law = \"robust\"", &format!("law = \"{law}\""))
                .replace("velocity_xi = 0.9", "velocity_xi = 0.7")
                .replace("null_space_gain = 3.0", "null_space_gain = 0.0")
                .replace(
                    "tracker_start = \"rest\"",
                    "tracker_start = \"differences\"",
                )
                .replace("k4 = 10.0", "k4 = 100.0");
            s = Scenario::from_toml(&text).unwrap();
        }
        // The values predate the safety layer (its joint-limit shield changes these runs by
        // ~1e-3 px): they pin the laws, so the comparison runs without it.
        s.safety.joint_limit_shield = false;
        s.safety.frame_gate = false;
        s.safety.joint_gate = false;
        let m = run(&s, &urdf, None).unwrap().metrics;
        eprintln!(
            "{name}: rms {:?} max |τ| {:?}",
            m.rms_px_last, m.max_abs_torque
        );
        assert!(
            (m.rms_px_last - rms).abs() < 1e-6,
            "{name}: rms {} vs {rms}",
            m.rms_px_last
        );
        assert!(
            (m.max_abs_torque - max_tau).abs() < 1e-6,
            "{name}: max |τ| {}",
            m.max_abs_torque
        );
    }
}

/// `p(θ̂) = det(M̂₁:₃,₁:₃)` of a logged estimate row (m11..m13, m21..m23, m31..m33).
fn p_of(t: &[f64]) -> f64 {
    let m = nalgebra::Matrix3::new(t[0], t[1], t[2], t[4], t[5], t[6], t[8], t[9], t[10]);
    m.determinant()
}

/// Issue 11, item 3: the barrier scenario. The estimate approaches rank < 3; the barrier (26) and
/// the rank guard (R10) keep `|p(θ̂)| ≥ ε − φ` with the sign of p(θ̂(0)) at every logged step,
/// the barrier is active, and tracking converges. The same run without the guard lets p fall
/// through the barrier and fails: the test discriminates.
#[test]
fn wang_liu_barrier_keeps_the_estimate_full_rank_and_tracks() {
    let (s, urdf) = load("wang-liu-barrier");
    let out = run(&s, &urdf, None).unwrap();
    let m = &out.metrics;
    eprintln!("wang-liu-barrier: {m:?}");
    assert!(m.success && m.rms_px_last < 1.0, "{m:?}");
    assert!(m.events.barrier_steps > 100, "{:?}", m.events);
    let est = out.channel("estimates").unwrap();
    let rows: Vec<&[f64]> = est.data.chunks(est.width).collect();
    let p0 = p_of(rows[0]);
    // ε = ½|p0|, φ = ε/4 (`PotentialParams::relative_to` with the default barrier_ratio).
    let floor = 0.5 * p0.abs() * 0.75;
    let ratio = |r: &[f64]| p_of(r) * p0.signum() / floor;
    let lowest = rows.iter().map(|r| ratio(r)).fold(f64::INFINITY, f64::min);
    assert!(lowest >= 1.0 - 1e-9, "p(θ̂)/(ε − φ) fell to {lowest}");
    assert!(lowest < 1.2, "the barrier was never approached: {lowest}");

    // The K2 condition (44), corrected (WL-E17), is checked at construction: the scenario's
    // K2 = 2e-5 passes (the run above); the seed-sized 1e-6 is refused, naming the bound.
    assert_eq!(s.controller["k2_check"].as_bool(), Some(true));
    let mut low = s.clone();
    low.controller.insert("k2".into(), toml::Value::Float(1e-6));
    let err = match run(&low, &urdf, None) {
        Err(e) => e.to_string(),
        Ok(o) => o.metrics.error.clone(),
    };
    assert!(err.contains("below the bound of eq. (44)"), "{err}");

    let mut s2 = s.clone();
    s2.controller
        .insert("rank_guard".into(), toml::Value::Boolean(false));
    let out2 = run(&s2, &urdf, None).unwrap();
    let est2 = out2.channel("estimates").unwrap();
    let lowest2 = est2
        .data
        .chunks(est2.width)
        .map(ratio)
        .fold(f64::INFINITY, f64::min);
    assert!(
        lowest2 < 0.5,
        "without the guard p(θ̂)/(ε − φ) stayed at {lowest2}"
    );
    assert!(!out2.metrics.success, "{:?}", out2.metrics);
}

/// Issue 11, item 4: the published experiment (Wang & Liu §IV) on the Rust plant: the paper's
/// intrinsics, initial estimates, 13-ms sampling and circle; converges noise-free and at 0.5 px.
#[test]
fn wang_liu_paper_converges_from_the_papers_initial_estimate() {
    let (s, urdf) = load("wang-liu-paper");
    assert_eq!(s.dt, 0.013);
    let out = run(&s, &urdf, None).unwrap();
    let m = &out.metrics;
    eprintln!("wang-liu-paper: {m:?}");
    assert!(m.success && m.rms_px_last < 0.5, "{m:?}");
    // The run starts from the paper's M̂ (m34 = 0.15 fixed): a_u = 2000, u0 = 300 px in row 1.
    let est = out.channel("estimates").unwrap();
    let first = &est.data[..est.width];
    let paper = [
        2000.0, 300.0, 0.0, 1245.0, 0.0, 300.0, -2000.0, -155.0, 0.0, 1.0, 0.0,
    ];
    for (a, b) in first.iter().zip(paper) {
        assert!((a - b).abs() <= 0.02 * 2000.0, "{first:?}");
    }
    let mut noisy = s.clone();
    noisy.camera.noise_px = 0.5;
    let m = run(&noisy, &urdf, None).unwrap().metrics;
    eprintln!("wang-liu-paper, 0.5 px: {m:?}");
    assert!(m.success && m.rms_px_last < 1.0, "{m:?}");
}

/// Issue 11 acceptance: the default law of `wang-liu-circle` tracks below 1 px at 0.5 px of
/// pixel noise (noise-free < 0.5 px: `wang_liu_circle_tracks_and_beats_the_miscalibrated_baseline`).
#[test]
fn wang_liu_circle_tracks_at_half_a_pixel_of_noise() {
    let (mut s, urdf) = load("wang-liu-circle");
    s.camera.noise_px = 0.5;
    let m = run(&s, &urdf, None).unwrap().metrics;
    eprintln!("wang-liu-circle, 0.5 px: {m:?}");
    assert!(m.success && m.rms_px_last < 1.0, "{m:?}");
}

/// `camera_model = "table1"` with R3's former threshold is the robust law as it was before R17
/// (the restricted camera and Table 1's adaptation laws): it reproduces that law's pin.
#[test]
fn table1_camera_model_reproduces_the_law_before_r17() {
    let (s, urdf) = load("leite-translation");
    let text = s
        .to_toml()
        .unwrap()
        .replace("camera_model = \"projective\"", "camera_model = \"table1\"")
        .replace("pinv_eps_rel = 0.005", "pinv_eps_rel = 0.05");
    let mut s = Scenario::from_toml(&text).unwrap();
    s.safety.joint_limit_shield = false;
    s.safety.frame_gate = false;
    s.safety.joint_gate = false;
    let m = run(&s, &urdf, None).unwrap().metrics;
    assert!(
        (m.rms_px_last - 0.1064110481379098).abs() < 1e-6,
        "rms {}",
        m.rms_px_last
    );
    assert!((m.max_abs_torque - 31.86829799398617).abs() < 1e-6);
}
