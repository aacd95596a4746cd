//! Fault injection, dropped frames, aborted runs and joint limits through the real runner
//! (`run_with`), observed by a law that records what it is handed (`recorder_law`).

mod recorder_law;

use recorder_law::Seen;
use uvs_core::control::registry::Registry;
use uvs_core::sim::runner::{run_with, RunOutput};
use uvs_core::sim::scenario::Scenario;

const URDF: &str = include_str!("../../../python/uvs/robots/data/gen3.urdf");

/// wang-liu-circle with the recorder law, 60 Hz camera, 20 ms latency, no noise, plus `extra`
/// TOML (faults, camera keys appended at the end). The safety layer of `ScenarioController::step`
/// is off, so that the law sees exactly what the fault injector hands over
/// (`faults_reach_the_safety_layer` checks them with it on).
fn scenario(extra: &str, fail_at: Option<f64>) -> Scenario {
    let base = include_str!("../../../python/uvs/scenarios/wang-liu-circle.toml");
    let start = base.find("[controller]").unwrap();
    let end = base.find("[estimates]").unwrap();
    let fail = fail_at.map_or(String::new(), |f| format!("fail_at_s = {f}\n"));
    let text = format!(
        "{}[controller]\nkind = \"recorder\"\nkp = 200.0\nkd = 20.0\n{fail}\n{}\n{extra}\n",
        &base[..start],
        &base[end..]
    );
    let reg = Registry::builtin().with(recorder_law::LAW);
    let mut s = Scenario::from_toml_with(&text, &reg).unwrap();
    s.camera.rate_hz = 60.0;
    s.camera.latency_s = 0.02;
    s.camera.noise_px = 0.0;
    s.safety.frame_gate = false;
    s.safety.joint_gate = false;
    s.safety.joint_limit_shield = false;
    s
}

fn run(s: &Scenario, d: f64) -> (RunOutput, Vec<Seen>) {
    recorder_law::take();
    let reg = Registry::builtin().with(recorder_law::LAW);
    let out = run_with(s, URDF, Some(d), &reg, true).unwrap();
    (out, recorder_law::take())
}

fn frames(seen: &[Seen]) -> Vec<(f64, f64, [[f64; 2]; 4])> {
    seen.iter()
        .filter_map(|s| s.frame.map(|(tc, c)| (s.t, tc, c)))
        .collect()
}

#[test]
fn occlusion_hides_every_frame_exposed_in_its_interval() {
    let s = scenario(
        "[[faults]]\nkind = \"occlusion\"\nstart_s = 0.5\nduration_s = 0.5\n",
        None,
    );
    let (out, seen) = run(&s, 1.5);
    let f = frames(&seen);
    assert!(f.iter().any(|x| x.1 < 0.5) && f.iter().any(|x| x.1 >= 1.0));
    assert!(
        f.iter().all(|x| !(0.5 - 1e-9..1.0 - 1e-9).contains(&x.1)),
        "a frame exposed during the occlusion was delivered"
    );
    // 30 frames of 60 Hz in 0.5 s, counted as delivered without the marker
    assert_eq!(out.metrics.frames_not_visible, 30);
    assert!(out.metrics.success || !out.metrics.failure_reason.is_empty());
}

#[test]
fn outlier_repeat_and_future_frames_are_handed_to_the_law_once_each() {
    let clean = scenario("", None);
    let faulty = scenario(
        "[[faults]]\nkind = \"outlier\"\nt_s = 0.3\noffset_px = [300.0, -20.0]\n\
         [[faults]]\nkind = \"repeat_frame\"\nt_s = 0.6\n\
         [[faults]]\nkind = \"future_frame\"\nt_s = 0.9\nahead_s = 0.5\n",
        None,
    );
    let (_, a) = run(&clean, 1.2);
    let (out, b) = run(&faulty, 1.2);
    assert_eq!(a.len(), b.len());
    let mut outliers = 0;
    let mut repeats = 0;
    let mut futures = 0;
    for (i, (x, y)) in a.iter().zip(b.iter()).enumerate() {
        assert_eq!(x.t, y.t);
        match (x.frame, y.frame) {
            (Some((ta, ca)), Some((tb, cb))) => {
                if tb != ta {
                    // the future frame: stamped t + ahead_s
                    assert!(y.t >= 0.9 && (tb - (y.t + 0.5)).abs() < 1e-12, "step {i}");
                    futures += 1;
                } else if ca != cb {
                    assert!(ta >= 0.3, "outlier before t_s at step {i}");
                    for k in 0..4 {
                        assert!((cb[k][0] - ca[k][0] - 300.0).abs() < 1e-9);
                        assert!((cb[k][1] - ca[k][1] + 20.0).abs() < 1e-9);
                    }
                    outliers += 1;
                }
            }
            (None, Some((tb, cb))) => {
                // the repeat: the previous step's frame again, same stamp and corners
                let prev = b[i - 1].frame.unwrap();
                assert_eq!((tb, cb), prev, "step {i}");
                assert!(b[i - 1].t >= 0.6);
                repeats += 1;
            }
            (Some(_), None) => panic!("a frame vanished at step {i}"),
            (None, None) => {}
        }
    }
    assert_eq!((outliers, repeats, futures), (1, 1, 1));
    // the first frame captured at/after 0.3 s is the outlier
    let first = frames(&b).into_iter().find(|f| f.1 >= 0.3).unwrap();
    let base = frames(&a).into_iter().find(|f| f.1 >= 0.3).unwrap();
    assert!((first.2[0][0] - base.2[0][0] - 300.0).abs() < 1e-9);
    assert!(out.metrics.steps == 1200);
}

#[test]
fn joint_faults_corrupt_one_sample_not_the_plant() {
    let s = scenario(
        "[[faults]]\nkind = \"wild_joint\"\nt_s = 0.5\njoint = \"joint_4\"\noffset_rad = 3.0\n\
         [[faults]]\nkind = \"velocity_spike\"\nt_s = 0.7\njoint = 0\nrad_s = 1000.0\n",
        None,
    );
    let (out, seen) = run(&s, 1.0);
    let qlog = &out.channel("q").unwrap().data;
    let k = 500; // the step at t = 0.5 s (logged: log_every divides it)
    assert_eq!(seen[k].t, 0.5);
    let j4 = 2; // joint_4 is the third active joint of the reduced Gen3
    let logged = qlog[(k / s.log_every) * 4 + j4];
    assert!(
        (seen[k].q[j4] - logged - 3.0).abs() < 1e-12,
        "the law saw the wild sample"
    );
    assert!(
        (seen[k - 1].q[j4] - seen[k + 1].q[j4]).abs() < 0.1,
        "the plant did not jump"
    );
    assert!((seen[k + 1].q[j4] - seen[k].q[j4] + 3.0).abs() < 0.1);
    let k = 700;
    assert!(seen[k].dq[0] > 900.0 && seen[k + 1].dq[0].abs() < 100.0);
    assert!(seen.iter().filter(|x| x.dq[0] > 900.0).count() == 1);
}

#[test]
fn dropped_frames_follow_the_rate_and_are_counted() {
    let mut s = scenario("", None);
    s.camera.drop_rate = 0.5;
    let (out, seen) = run(&s, 2.0);
    let m = &out.metrics;
    assert_eq!(m.frames, 120);
    assert!(
        (45..=75).contains(&m.frames_dropped),
        "{}",
        m.frames_dropped
    );
    // every exposed frame is dropped or delivered, but for those still in flight (20 ms) at the end
    let delivered = frames(&seen).len();
    let accounted = delivered + m.frames_dropped;
    assert!(
        accounted <= m.frames && accounted + 2 >= m.frames,
        "{accounted}"
    );
    // deterministic per seed, different for another seed
    let stamps = |v: &[Seen]| frames(v).iter().map(|f| f.1).collect::<Vec<_>>();
    let (again, seen2) = run(&s, 2.0);
    assert_eq!(again.metrics.frames_dropped, m.frames_dropped);
    assert_eq!(stamps(&seen2), stamps(&seen));
    s.seed += 1;
    let (_, seen3) = run(&s, 2.0);
    assert_ne!(stamps(&seen3), stamps(&seen));
}

#[test]
fn a_run_that_fails_midway_still_has_its_metrics_and_logs() {
    let s = scenario("", Some(0.5));
    let reg = Registry::builtin().with(recorder_law::LAW);
    let out = run_with(&s, URDF, Some(1.0), &reg, true).unwrap();
    let m = &out.metrics;
    assert_eq!(m.aborted_at_s, Some(0.5));
    assert!(!m.success);
    assert!(
        m.failure_reason.starts_with("aborted at t = 0.500 s: ")
            && m.error.contains("told to fail"),
        "{}",
        m.failure_reason
    );
    assert_eq!(m.steps, 500);
    assert!(
        m.rms_px_last.is_nan(),
        "aborted before the last 20 %: no tracking error"
    );
    assert_eq!(out.channel("t").unwrap().data.len(), 50);
    // invalid arguments are still errors before the run
    assert!(run_with(&s, URDF, Some(-1.0), &reg, true).is_err());
}

#[test]
fn success_follows_the_scenario_criterion() {
    // the recorder's desired point is the last (noisy) centroid: an error of a fraction of a px
    let mut s = scenario("[success]\nrms_px_max = 1e-3\n", None);
    s.camera.noise_px = 0.5;
    let (out, _) = run(&s, 0.5);
    assert!(!out.metrics.success);
    assert!(
        out.metrics.failure_reason.contains("rms_px_last"),
        "{}",
        out.metrics.failure_reason
    );
    let s = scenario(
        "[success]\nrms_px_max = 1e9\nrequire_torques_within_limits = false\n",
        None,
    );
    let (out, _) = run(&s, 0.5);
    assert!(out.metrics.joints_within_limits);
    assert!(out.metrics.min_joint_margin > 0.0 && out.metrics.min_joint_margin.is_finite());
    assert!(out.metrics.success, "{}", out.metrics.failure_reason);
    assert!(out.metrics.failure_reason.is_empty());
}

#[test]
fn bad_faults_are_refused_naming_the_key() {
    let reg = Registry::builtin().with(recorder_law::LAW);
    let base = include_str!("../../../python/uvs/scenarios/wang-liu-circle.toml");
    for (extra, key) in [
        (
            "[[faults]]\nkind = \"occlusion\"\nstart_s = 1.0\nduration_s = -1.0\n",
            "faults[0].duration_s",
        ),
        (
            "[[faults]]\nkind = \"occlusoin\"\nstart_s = 1.0\nduration_s = 1.0\n",
            "occlusoin",
        ),
        ("[[faults]]\nkind = \"outlier\"\nt_s = 1.0\n", "offset_px"),
        (
            "[[faults]]\nkind = \"repeat_frame\"\nt_s = 1.0\nextra = 2\n",
            "extra",
        ),
        ("[success]\nrms_px_max = 0.0\n", "success.rms_px_max"),
    ] {
        let text = format!("{base}\n{extra}");
        let err = Scenario::from_toml_with(&text, &reg)
            .unwrap_err()
            .to_string();
        assert!(err.contains(key), "{key}: {err}");
    }
    let mut s = scenario("", None);
    s.camera.drop_rate = 1.0;
    assert!(s
        .validate()
        .unwrap_err()
        .to_string()
        .contains("camera.drop_rate"));
    // an unknown joint is refused when the arm is known (before the run)
    let s = scenario(
        "[[faults]]\nkind = \"wild_joint\"\nt_s = 0.5\njoint = \"joint_3\"\noffset_rad = 1.0\n",
        None,
    );
    let err = run_with(&s, URDF, Some(1.0), &reg, true)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("faults[0].joint") && err.contains("joint_6"),
        "{err}"
    );
}

#[test]
fn faults_reach_the_safety_layer() {
    let mut s = scenario(
        "[[faults]]\nkind = \"future_frame\"\nt_s = 0.5\nahead_s = 0.5\n\
         [[faults]]\nkind = \"repeat_frame\"\nt_s = 0.7\n\
         [[faults]]\nkind = \"wild_joint\"\nt_s = 0.6\njoint = 1\noffset_rad = 3.0\n",
        None,
    );
    s.safety = Scenario::from_toml(include_str!(
        "../../../python/uvs/scenarios/wang-liu-circle.toml"
    ))
    .unwrap()
    .safety;
    assert!(s.safety.frame_gate && s.safety.joint_gate);
    let (out, seen) = run(&s, 1.0);
    let e = &out.metrics.events;
    assert_eq!((e.frames_future, e.frames_stale), (1, 1), "{e:?}");
    assert!(e.joint_samples_rejected >= 1, "{e:?}");
    // the law never saw the future stamp nor the wild sample
    assert!(seen.iter().all(|x| x.frame.is_none_or(|f| f.0 <= x.t)));
    assert!(seen.windows(2).all(|w| (w[1].q[1] - w[0].q[1]).abs() < 0.1));
}
