//! The Rust plant and closed-loop runner: the Gen3's true dynamics, an ideal camera with rate,
//! latency and noise, desired trajectories, scenario files and batch runs.

pub mod batch;
pub mod camera;
pub mod faults;
pub mod metrics;
pub mod plant;
pub mod runner;
pub mod scenario;
pub mod trajectory;
