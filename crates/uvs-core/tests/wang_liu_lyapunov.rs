//! The Lyapunov test that can fail (`docs/theory.md`, "The robust law", R5): on the Rust plant,
//! noise-free, every control period, the camera-adaptation term `V_θ = ½ΔθᵀΓΔθ` of eq. (38)
//! must not grow by more than the explicit-Euler term `½‖θ̂_{k+1} − θ̂_k‖²_Γ` (the discretisation
//! error: `V_θ(k+1) − V_θ(k) = Δθ_kᵀΓδ_k + ½‖δ_k‖²_Γ` with `δ_k` the step, and the law makes the
//! first-order term non-positive). The robust law passes; the printed law fails the same check.

use nalgebra::Vector2;
use std::path::PathBuf;
use uvs_core::sim::camera::CameraSim;
use uvs_core::sim::plant::Plant;
use uvs_core::sim::runner::ScenarioController;
use uvs_core::sim::scenario::Scenario;

fn load(law: &str) -> (Scenario, String) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(root.join("python/uvs/scenarios/wang-liu-circle.toml"))
        .unwrap()
        .replace("law = \"robust\" ", &format!("law = \"{law}\""))
        // The seed's slower dynamics adaptation (K4 = 100): a larger tracking error ĥ, which
        // the printed law's regression terms feed into θ̂ (with K4 = 10 they stay below its
        // gradient term on this run and the printed law passes too).
        .replace("k4 = 10.0", "k4 = 100.0");
    // The printed law is run as it was recorded (before issue 10's R12 and posture task): the
    // ξ = 0.7 trackers started from finite differences and no null-space task. Its noisier ẏ
    // is what drives the regression terms of (32) here; with the smoother trackers and the
    // posture task of the default scenario it no longer exceeds the Euler term on this run.
    let text = if law == "printed" {
        text.replace(
            "velocity_xi = 0.9",
            "velocity_xi = 0.7\ntracker_start = \"differences\"",
        )
        .replace("null_space_gain = 3.0", "null_space_gain = 0.0")
    } else {
        text
    };
    let s = Scenario::from_toml(&text).unwrap();
    let urdf = std::fs::read_to_string(root.join("python/uvs/robots/data/gen3_seed.urdf")).unwrap();
    (s, urdf)
}

/// Per period: (ΔV_joint, ΔV_θ, ΔV_φ, ½‖δ‖²_Γ, V_θ) over `seconds` of the scenario.
fn v_terms(law: &str, seconds: f64) -> Vec<[f64; 5]> {
    let (s, urdf) = load(law);
    assert_eq!(s.camera.noise_px, 0.0);
    let mut ctl = ScenarioController::new(&s, &urdf).unwrap();
    let n = ctl.dof();
    let mut plant = Plant::new(
        ctl.model().clone(),
        s.robot.tip(),
        ctl.marker_corners(),
        s.robot.damping,
        s.robot.payload_kg,
        ctl.q0(),
    )
    .unwrap();
    let c = &s.camera;
    let mut cam =
        CameraSim::new(*ctl.camera(), c.rate_hz, c.latency_s, c.noise_px, s.seed).unwrap();
    let steps = (seconds / s.dt).round() as usize;
    let mut out = Vec::with_capacity(steps);
    let mut prev: Option<[f64; 4]> = None;
    for step in 0..steps {
        let t = step as f64 * s.dt;
        if cam.due(t) {
            let corners = plant.marker_corners().unwrap();
            cam.capture(t, &corners, false);
        }
        let frame = cam.deliver(t).filter(|f| f.visible);
        let q = plant.q().to_vec();
        let dq = plant.dq().to_vec();
        let tau = ctl
            .step(
                t,
                s.dt,
                &q,
                &dq,
                frame.as_ref().map(|f| (f.t_capture, &f.corners)),
            )
            .unwrap()
            .to_vec();
        let v = ctl.telemetry().lyapunov_terms;
        if let Some(p) = prev {
            out.push([v[0] - p[0], v[1] - p[1], v[2] - p[2], v[3], v[1]]);
        }
        prev = Some(v);
        plant.step(&tau[..n], s.dt).unwrap();
    }
    let _ = Vector2::<f64>::zeros();
    out
}

/// Periods in which V_θ grew by more than the Euler term (relative float tolerance 1e-12).
fn violations(d: &[[f64; 5]]) -> (usize, f64) {
    let mut count = 0;
    let mut worst = 0.0f64;
    for r in d {
        let excess = r[1] - r[3];
        let tol = 1e-12 * r[4].abs() + 1e-300;
        if excess > tol {
            count += 1;
        }
        worst = worst.max(excess / r[4].abs().max(1e-300));
    }
    (count, worst)
}

#[test]
fn camera_term_of_v_never_grows_beyond_the_euler_step_for_the_robust_law_only() {
    // The robust law's camera term is `½ΔθᵀMΔθ` in the information filter's metric, which the
    // first camera frame (t = latency = 10 ms) establishes (`docs/theory.md`, R9): the check
    // starts after it (50 periods).
    let robust = v_terms("robust", 20.0).split_off(50);
    let (count, worst) = violations(&robust);
    let grows = robust.iter().filter(|r| r[1] > 0.0).count();
    let max_step = robust
        .iter()
        .map(|r| r[3] / r[4].max(1e-300))
        .fold(0.0, f64::max);
    eprintln!(
        "robust: {} periods, V_θ grew in {grows} (each by at most the Euler term: max relative \
         Euler term {max_step:.3e}), beyond it in {count} (worst relative excess {worst:.3e}); \
         V_θ {:.6e} -> {:.6e}",
        robust.len(),
        robust[0][4],
        robust.last().unwrap()[4]
    );
    assert_eq!(
        count, 0,
        "V_θ exceeded the Euler bound (worst relative {worst:e})"
    );
    assert!(robust.last().unwrap()[4] < robust[0][4]);

    let printed = v_terms("printed", 20.0);
    let (pcount, pworst) = violations(&printed);
    eprintln!(
        "printed: V_θ grew beyond the Euler term in {pcount} of {} periods (worst relative {pworst:.3e}); V_θ {:.6e} -> {:.6e}",
        printed.len(),
        printed[0][4],
        printed.last().unwrap()[4]
    );
    assert!(
        pcount > printed.len() / 10,
        "the printed law should fail the per-period check ({pcount} violations)"
    );
}
