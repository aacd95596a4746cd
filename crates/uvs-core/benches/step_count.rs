//! A fixed workload for counting instructions per control period with callgrind (the
//! criterion benches run a time-dependent number of iterations, so their counts mix different
//! parts of the recording). Records each controller's `camera_rate` stream as the
//! `controllers` bench does (2,000 periods of its built-in scenario), then replays it once
//! through a fresh controller inside [`replay_counted`]:
//!
//! ```text
//! cargo bench -p uvs-core --bench step_count --no-run      # prints the binary
//! valgrind --tool=callgrind --toggle-collect='*replay_counted*' <binary> leite
//! callgrind_annotate callgrind.out.<pid>                   # total / 2,000 = per period
//! ```
//!
//! The argument is a controller label (`leite`, `wang_liu_k1`, `wang_liu_k4`, `ibvs`); without
//! one (as `cargo bench` runs it) every controller is replayed and nothing is printed but the
//! periods and a checksum of the torques.
use std::hint::black_box;

#[path = "../tests/support/gen3_loop.rs"]
mod support;
use support::{step_ctl, Ctl, Input, Kind, Setup};

const RECORD: usize = 2000;

/// Steps `ctl` (fresh, built outside: construction is not counted) through every recorded
/// period; returns the sum of the torques (so that nothing is optimised away).
#[inline(never)]
fn replay_counted(ctl: &mut Ctl, dt: f64, rec: &[Input]) -> f64 {
    let mut sum = 0.0;
    for inp in rec {
        let tau = step_ctl(ctl, black_box(inp), dt).expect("replayed step");
        sum += tau.iter().sum::<f64>();
    }
    sum
}

fn main() {
    let want: Option<String> = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    for kind in Kind::ALL {
        if want.as_deref().is_some_and(|w| w != kind.label()) {
            continue;
        }
        let setup = Setup::new(kind);
        let rec = setup.record(RECORD, None, false);
        let mut ctl = setup.controller();
        let sum = replay_counted(&mut ctl, setup.scenario.dt, &rec);
        println!(
            "{}: {} periods, torque checksum {sum:e}",
            kind.label(),
            rec.len()
        );
    }
}
