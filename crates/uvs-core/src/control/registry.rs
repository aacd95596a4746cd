//! The registry of control laws: one [`LawEntry`] per law, found by the scenario's
//! `controller.kind`. An entry normalises its `[controller]` section (defaults filled in,
//! unknown keys and bad ranges rejected) and builds the law from it and a [`BuildContext`].
//!
//! Adding a law is one folder under `control/` (kernels, controller, config with its `LAW`
//! entry, tests) plus one line in [`BUILTIN`] — see `docs/architecture.md`. A program can also
//! extend a registry at run time with [`Registry::with`] (the toy-law test does).

use super::servo::{Desired, Servo};
use crate::dynamics::Model;
use crate::error::{Result, UvsError};
use crate::identify::FourierTrajectory;
use crate::sim::camera::PinholeCamera;
use crate::sim::scenario::Scenario;
use nalgebra::Vector2;
use serde::de::DeserializeOwned;
use serde::Serialize;

/// What a law's builder gets: the scenario, the arm, the true camera (for the truth the
/// telemetry compares against and for scaling gains to the scene) and the initial state.
pub struct BuildContext<'a> {
    pub scenario: &'a Scenario,
    /// The arm (active joints only) with its true inertial parameters.
    pub model: &'a Model,
    /// The true camera.
    pub camera: &'a PinholeCamera,
    /// Initial joint angles (URDF convention).
    pub q0: &'a [f64],
    /// Marker corners and centre in the tip link's frame.
    pub marker_corners: [[f64; 3]; 4],
    pub marker_centre: [f64; 3],
    /// True image of the marker's corners at `q0`.
    pub image0: [Vector2<f64>; 4],
    /// The scenario's desired features (for a joint-space trajectory: the first image, held).
    pub desired: Desired,
    /// The scenario's joint-space trajectory (`[trajectory] kind = "excitation"`, designed by
    /// the runner), `None` for an image-space trajectory.
    pub joint_trajectory: Option<&'a FourierTrajectory>,
    /// Initial estimate of the inertial parameters (drawn from the scenario's errors).
    pub phi0: &'a [f64],
    /// Torque limits of the active joints.
    pub tau_limit: &'a [f64],
}

/// Fills defaults into a law's `[controller]` table and validates it.
pub type NormalizeFn = fn(&toml::Table) -> Result<toml::Table>;
/// Builds the law from its normalised `[controller]` table.
pub type BuildFn = fn(&BuildContext<'_>, &toml::Table) -> Result<Box<dyn Servo>>;

/// One control law.
#[derive(Clone, Copy)]
pub struct LawEntry {
    /// The `controller.kind` that selects it.
    pub kind: &'static str,
    /// One line for listings.
    pub summary: &'static str,
    pub normalize: NormalizeFn,
    pub build: BuildFn,
}

/// The built-in laws: one line per law.
pub const BUILTIN: &[LawEntry] = &[
    super::leite::config::LAW,
    super::wang_liu::config::LAW,
    super::ibvs::config::LAW,
    super::joint_tracking::config::LAW,
];

/// A set of laws.
#[derive(Clone)]
pub struct Registry {
    entries: Vec<LawEntry>,
}

impl Default for Registry {
    fn default() -> Self {
        Registry::builtin()
    }
}

impl Registry {
    /// The built-in laws ([`BUILTIN`]).
    pub fn builtin() -> Registry {
        Registry {
            entries: BUILTIN.to_vec(),
        }
    }

    /// This registry plus `entry` (replacing a law of the same kind).
    pub fn with(mut self, entry: LawEntry) -> Registry {
        self.entries.retain(|e| e.kind != entry.kind);
        self.entries.push(entry);
        self
    }

    /// The law of `kind`, or an error listing the known kinds.
    pub fn get(&self, kind: &str) -> Result<&LawEntry> {
        self.entries.iter().find(|e| e.kind == kind).ok_or_else(|| {
            UvsError::Model(format!(
                "scenario: controller.kind: unknown law {kind:?}; known: {}",
                self.kinds().join(", ")
            ))
        })
    }

    /// The known kinds.
    pub fn kinds(&self) -> Vec<&'static str> {
        self.entries.iter().map(|e| e.kind).collect()
    }

    /// The entries.
    pub fn entries(&self) -> &[LawEntry] {
        &self.entries
    }
}

/// The usual [`NormalizeFn`]: deserialise `table` (without `kind`) into the law's config type
/// `T` (which should deny unknown fields), run `validate`, serialise back with `kind` first.
pub fn normalize_as<T: DeserializeOwned + Serialize>(
    kind: &str,
    table: &toml::Table,
    validate: fn(&T) -> Result<()>,
) -> Result<toml::Table> {
    let cfg: T = parse_config(table)?;
    validate(&cfg)?;
    let mut out = toml::Table::new();
    out.insert("kind".into(), toml::Value::String(kind.into()));
    let v = toml::Value::try_from(&cfg)
        .map_err(|e| UvsError::Model(format!("scenario: controller: {e}")))?;
    if let toml::Value::Table(t) = v {
        out.extend(t);
    }
    Ok(out)
}

/// Deserialises a `[controller]` table (its `kind` removed) into a law's config type.
pub fn parse_config<T: DeserializeOwned>(table: &toml::Table) -> Result<T> {
    let mut t = table.clone();
    t.remove("kind");
    toml::Value::Table(t)
        .try_into()
        .map_err(|e| UvsError::Model(format!("scenario: controller: {e}")))
}
