//! A law added through the documented recipe only: its folder (`tests/toy_law/`) and one
//! registry line. The scenario is parsed against the extended registry, normalised by the law's
//! own config, and run by the unchanged runner.

mod toy_law;

use uvs_core::control::registry::Registry;
use uvs_core::sim::runner::run_with;
use uvs_core::sim::scenario::Scenario;

const URDF: &str = include_str!("../../../python/uvs/robots/data/gen3.urdf");

fn scenario_text(controller: &str) -> String {
    let base = include_str!("../../../python/uvs/scenarios/wang-liu-circle.toml");
    let start = base.find("[controller]").unwrap();
    let end = base.find("[estimates]").unwrap();
    format!("{}{controller}\n\n{}", &base[..start], &base[end..])
}

#[test]
fn a_toy_law_runs_through_the_registry() {
    let registry = Registry::builtin().with(toy_law::LAW);
    assert!(registry.kinds().contains(&"joint-hold"));
    let text = scenario_text("[controller]\nkind = \"joint-hold\"\nkp = 200.0\nkd = 20.0");
    // The built-in registry does not know the law: one clear error naming the known kinds.
    let err = Scenario::from_toml(&text).unwrap_err().to_string();
    assert!(
        err.contains("joint-hold") && err.contains("wang-liu"),
        "{err}"
    );
    let s = Scenario::from_toml_with(&text, &registry).unwrap();
    assert_eq!(s.controller_kind(), "joint-hold");
    // The law's own schema is enforced (unknown key, bad value).
    let bad = scenario_text("[controller]\nkind = \"joint-hold\"\nkp = 200.0\nkd = 20.0\nki = 1.0");
    assert!(Scenario::from_toml_with(&bad, &registry).is_err());
    let bad = scenario_text("[controller]\nkind = \"joint-hold\"\nkp = -1.0\nkd = 20.0");
    assert!(Scenario::from_toml_with(&bad, &registry).is_err());
    // Run by the unchanged runner: with the nominal gravity 30 % off, the PD holds the arm near
    // its initial configuration (steady-state error g_err / kp), and the logs are complete.
    let out = run_with(&s, URDF, Some(2.0), &registry, true).unwrap();
    let q = &out.channel("q").unwrap().data;
    let q0 = s.robot.initial_q.as_ref().unwrap();
    let last = &q[q.len() - 4..];
    for (a, b) in last.iter().zip(q0.iter()) {
        assert!((a - b).abs() < 0.05, "held: {last:?} vs {q0:?}");
    }
    assert!(out.metrics.torque_within_limits);
    let v = &out.channel("lyapunov").unwrap().data;
    assert!(v.iter().all(|x| x.is_finite()) && v.last().unwrap() > &0.0);
}
