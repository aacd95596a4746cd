//! Many closed loops at once: the scenarios of a batch run on a rayon thread pool, metrics only
//! (no per-step logs), each run isolated — an error or a panic in one run is that run's result,
//! never the batch's. This is the fast path of `uvs sweep` on the Rust plant.
//!
//! Every run is a pure function of its scenario (seeded by `scenario.seed`), so a batch's
//! results do not depend on the number of threads or on scheduling: `results[i]` is the run of
//! `jobs[i]`, bit for bit the metrics of [`runner::run`] called alone.

use super::metrics::Metrics;
use super::runner;
use super::scenario::Scenario;
use crate::control::registry::Registry;
use crate::error::{Result, UvsError};
use rayon::prelude::*;
use std::panic::{catch_unwind, AssertUnwindSafe};

/// One run of a batch: a scenario, the text of its robot's URDF, and the run length
/// (`None`: the scenario's `duration_s`).
#[derive(Debug, Clone, Copy)]
pub struct Job<'a> {
    pub scenario: &'a Scenario,
    pub urdf: &'a str,
    pub duration: Option<f64>,
}

/// The outcome of one run: its metrics, or the error (or panic) message.
pub type JobResult = std::result::Result<Metrics, String>;

fn run_one(job: &Job<'_>, registry: &Registry) -> JobResult {
    match catch_unwind(AssertUnwindSafe(|| {
        runner::run_with(job.scenario, job.urdf, job.duration, registry, false).map(|o| o.metrics)
    })) {
        Ok(Ok(m)) => Ok(m),
        Ok(Err(e)) => Err(e.to_string()),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            Err(format!("panic: {msg}"))
        }
    }
}

/// Runs every job with the built-in laws on a pool of `threads` threads (0: one per core) and
/// returns one result per job, in order. Fails only when `threads` is unusable or the pool
/// cannot be built.
pub fn run_batch(jobs: &[Job<'_>], threads: usize) -> Result<Vec<JobResult>> {
    run_batch_with(jobs, threads, &Registry::builtin())
}

/// [`run_batch`] with the laws of `registry`.
pub fn run_batch_with(
    jobs: &[Job<'_>],
    threads: usize,
    registry: &Registry,
) -> Result<Vec<JobResult>> {
    if threads > 1024 {
        return Err(UvsError::Domain {
            arg: "threads",
            reason: "at most 1024",
        });
    }
    if threads == 1 || jobs.len() <= 1 {
        return Ok(jobs.iter().map(|j| run_one(j, registry)).collect());
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("uvs-batch-{i}"))
        .build()
        .map_err(|e| UvsError::Model(format!("batch: cannot build the thread pool: {e}")))?;
    // One job per task (runs last tens of milliseconds: scheduling costs nothing).
    Ok(pool.install(|| {
        jobs.par_iter()
            .with_max_len(1)
            .map(|j| run_one(j, registry))
            .collect::<Vec<_>>()
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    const URDF: &str = include_str!("../../../../python/uvs/robots/data/gen3.urdf");
    const LEITE: &str = include_str!("../../../../python/uvs/scenarios/leite-translation.toml");
    const WANG_LIU: &str = include_str!("../../../../python/uvs/scenarios/wang-liu-circle.toml");

    fn scenarios() -> Vec<Scenario> {
        let mut out = Vec::new();
        for (i, text) in [LEITE, WANG_LIU, LEITE].iter().enumerate() {
            let mut s = Scenario::from_toml(text).unwrap();
            s.seed = 100 + i as u64;
            s.camera.noise_px = 0.5;
            out.push(s);
        }
        // A run that fails inside the runner (a frozen joint state is fine, but a camera the
        // runner rejects is not): the batch must carry on.
        let mut bad = out[0].clone();
        bad.camera.look_at = bad.camera.position;
        out.push(bad);
        out
    }

    #[test]
    fn batch_results_equal_single_runs_whatever_the_thread_count() {
        let sc = scenarios();
        let jobs: Vec<Job<'_>> = sc
            .iter()
            .map(|s| Job {
                scenario: s,
                urdf: URDF,
                duration: Some(0.3),
            })
            .collect();
        let one = run_batch(&jobs, 1).unwrap();
        let two = run_batch(&jobs, 2).unwrap();
        assert_eq!(one.len(), jobs.len());
        let strip = |r: &JobResult| {
            r.clone().map(|mut m| {
                m.wall_s = 0.0;
                m.realtime_factor = 0.0;
                m
            })
        };
        // Compared through `Debug` (shortest round-trip floats: exact), because an image run's
        // joint-space metrics are NaN and NaN != NaN.
        for (i, (a, b)) in one.iter().zip(two.iter()).enumerate() {
            assert_eq!(
                format!("{:?}", strip(a)),
                format!("{:?}", strip(b)),
                "job {i}"
            );
        }
        for (i, s) in sc.iter().enumerate().take(3) {
            let alone = runner::run(s, URDF, Some(0.3)).unwrap().metrics;
            let m = one[i].as_ref().unwrap();
            assert_eq!(m.rms_px_last.to_bits(), alone.rms_px_last.to_bits());
            assert_eq!(m.max_abs_torque.to_bits(), alone.max_abs_torque.to_bits());
            assert_eq!(m.frames, alone.frames);
            assert_eq!(m.steps, 300);
        }
        // Different seeds give different noise, hence different errors.
        assert_ne!(
            one[0].as_ref().unwrap().rms_px_last,
            one[2].as_ref().unwrap().rms_px_last
        );
        let err = one[3].as_ref().unwrap_err();
        assert!(err.contains("look_at"), "{err}");
        assert!(run_batch(&jobs, 5000).is_err());
    }
}
