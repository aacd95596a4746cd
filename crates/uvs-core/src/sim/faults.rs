//! Fault injection, the one implementation both plants use (the Rust runner and, through the
//! bindings, the PyBullet lab): the scenario's `[[faults]]` list, applied between the camera and
//! the controller (frames) and between the joint sensors and the controller (joint samples).
//! The plant's true state is never touched.
//!
//! Where each fault acts, identically on both plants:
//! * `occlusion { start_s, duration_s }` — at exposure: a frame exposed in
//!   `[start_s, start_s + duration_s)` does not see the marker ([`FaultInjector::hidden`]), so no
//!   frame from that interval reaches the controller;
//! * `outlier { t_s, offset_px = [du, dv] }`, `repeat_frame { t_s }`,
//!   `future_frame { t_s, ahead_s }` — on the frame handed to the controller
//!   ([`FaultInjector::frame`]): the first delivered frame captured at or after `t_s` has every
//!   corner shifted by the offset; the first frame delivered at or after `t_s` is handed over
//!   again (same capture stamp, same corners) on the next control step that receives no new
//!   frame; the first frame delivered at or after `t_s` is stamped `t + ahead_s` (`t` the step's
//!   time, so the stamp lies `ahead_s` in the future);
//! * `wild_joint { t_s, joint, offset_rad }`, `velocity_spike { t_s, joint, rad_s }` — on the
//!   joint sample of the first control step at or after `t_s` ([`FaultInjector::joints`]):
//!   `q[joint] += offset_rad`, resp. `dq[joint] += rad_s`, for that one step. `joint` is an
//!   active joint's name or its index (0-based) among the active joints.

use crate::error::{Result, UvsError};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// An active joint by URDF name or 0-based index among the active joints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum JointRef {
    Index(usize),
    Name(String),
}

/// One `[[faults]]` entry, selected by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FaultConfig {
    Occlusion {
        start_s: f64,
        duration_s: f64,
    },
    Outlier {
        t_s: f64,
        offset_px: [f64; 2],
    },
    RepeatFrame {
        t_s: f64,
    },
    FutureFrame {
        t_s: f64,
        ahead_s: f64,
    },
    WildJoint {
        t_s: f64,
        joint: JointRef,
        offset_rad: f64,
    },
    VelocitySpike {
        t_s: f64,
        joint: JointRef,
        rad_s: f64,
    },
}

/// Largest number of `[[faults]]` entries of a scenario.
pub const MAX_FAULTS: usize = 32;

impl FaultConfig {
    /// The kind's name (as in the scenario).
    pub fn kind(&self) -> &'static str {
        match self {
            FaultConfig::Occlusion { .. } => "occlusion",
            FaultConfig::Outlier { .. } => "outlier",
            FaultConfig::RepeatFrame { .. } => "repeat_frame",
            FaultConfig::FutureFrame { .. } => "future_frame",
            FaultConfig::WildJoint { .. } => "wild_joint",
            FaultConfig::VelocitySpike { .. } => "velocity_spike",
        }
    }

    /// When the fault's effect ends (s): the end of an occlusion, else its `t_s`.
    pub fn end_s(&self) -> f64 {
        match *self {
            FaultConfig::Occlusion {
                start_s,
                duration_s,
            } => start_s + duration_s,
            FaultConfig::Outlier { t_s, .. }
            | FaultConfig::RepeatFrame { t_s }
            | FaultConfig::FutureFrame { t_s, .. }
            | FaultConfig::WildJoint { t_s, .. }
            | FaultConfig::VelocitySpike { t_s, .. } => t_s,
        }
    }
}

/// Checks the ranges of a `[[faults]]` list (`joints`: the active joints' names, or `None` to
/// check joint names later); every error names the entry and its key, e.g.
/// `scenario: faults[1].duration_s must be positive`.
pub fn validate(faults: &[FaultConfig], joints: Option<&[String]>) -> Result<()> {
    if faults.len() > MAX_FAULTS {
        return Err(UvsError::Model(format!(
            "scenario: faults: at most {MAX_FAULTS} entries, got {}",
            faults.len()
        )));
    }
    for (i, f) in faults.iter().enumerate() {
        let bad = |key: &str, what: &str| {
            Err(UvsError::Model(format!(
                "scenario: faults[{i}].{key} ({}) {what}",
                f.kind()
            )))
        };
        let time = |key: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                bad(key, "must be a finite time >= 0 s")
            }
        };
        match f {
            FaultConfig::Occlusion {
                start_s,
                duration_s,
            } => {
                time("start_s", *start_s)?;
                if !(duration_s.is_finite() && *duration_s > 0.0) {
                    return bad("duration_s", "must be positive");
                }
            }
            FaultConfig::Outlier { t_s, offset_px } => {
                time("t_s", *t_s)?;
                if !offset_px.iter().all(|v| v.is_finite()) {
                    return bad("offset_px", "must be two finite pixel offsets [du, dv]");
                }
            }
            FaultConfig::RepeatFrame { t_s } => time("t_s", *t_s)?,
            FaultConfig::FutureFrame { t_s, ahead_s } => {
                time("t_s", *t_s)?;
                if !(ahead_s.is_finite() && *ahead_s > 0.0) {
                    return bad("ahead_s", "must be positive");
                }
            }
            FaultConfig::WildJoint {
                t_s,
                joint,
                offset_rad: v,
            }
            | FaultConfig::VelocitySpike {
                t_s,
                joint,
                rad_s: v,
            } => {
                time("t_s", *t_s)?;
                let key = if matches!(f, FaultConfig::WildJoint { .. }) {
                    "offset_rad"
                } else {
                    "rad_s"
                };
                if !v.is_finite() {
                    return bad(key, "must be finite");
                }
                if let Some(names) = joints {
                    joint_index(joint, names).map_err(|e| {
                        UvsError::Model(format!("scenario: faults[{i}].joint ({}): {e}", f.kind()))
                    })?;
                }
            }
        }
    }
    Ok(())
}

fn joint_index(j: &JointRef, names: &[String]) -> std::result::Result<usize, String> {
    match j {
        JointRef::Index(k) if *k < names.len() => Ok(*k),
        JointRef::Index(k) => Err(format!(
            "index {k} out of range ({} active joints)",
            names.len()
        )),
        JointRef::Name(s) => names.iter().position(|n| n == s).ok_or_else(|| {
            format!(
                "unknown joint {s:?}; the active joints are {}",
                names.join(", ")
            )
        }),
    }
}

#[derive(Debug, Clone, Copy)]
enum Armed {
    Occlusion {
        start: f64,
        end: f64,
    },
    Outlier {
        t: f64,
        offset: Vector2<f64>,
    },
    Repeat {
        t: f64,
    },
    Future {
        t: f64,
        ahead: f64,
    },
    Joint {
        t: f64,
        joint: usize,
        dq: bool,
        v: f64,
    },
}

/// The faults of one run, in the order given; allocation-free after construction.
#[derive(Debug, Clone)]
pub struct FaultInjector {
    faults: [Option<(Armed, bool)>; MAX_FAULTS],
    /// A frame to hand over again on the next step without a new one.
    repeat: Option<(f64, [Vector2<f64>; 4])>,
    applied: u64,
}

/// A frame as the controller receives it: capture stamp and the marker's four corners.
pub type FaultFrame = (f64, [Vector2<f64>; 4]);

impl FaultInjector {
    /// The injector of a validated `[[faults]]` list for an arm whose active joints are `joints`.
    pub fn new(faults: &[FaultConfig], joints: &[String]) -> Result<Self> {
        validate(faults, Some(joints))?;
        let mut out = [None; MAX_FAULTS];
        for (slot, f) in out.iter_mut().zip(faults) {
            let a = match f {
                FaultConfig::Occlusion {
                    start_s,
                    duration_s,
                } => Armed::Occlusion {
                    start: *start_s,
                    end: start_s + duration_s,
                },
                FaultConfig::Outlier { t_s, offset_px } => Armed::Outlier {
                    t: *t_s,
                    offset: Vector2::new(offset_px[0], offset_px[1]),
                },
                FaultConfig::RepeatFrame { t_s } => Armed::Repeat { t: *t_s },
                FaultConfig::FutureFrame { t_s, ahead_s } => Armed::Future {
                    t: *t_s,
                    ahead: *ahead_s,
                },
                FaultConfig::WildJoint {
                    t_s,
                    joint,
                    offset_rad,
                } => Armed::Joint {
                    t: *t_s,
                    joint: joint_index(joint, joints).map_err(UvsError::Model)?,
                    dq: false,
                    v: *offset_rad,
                },
                FaultConfig::VelocitySpike { t_s, joint, rad_s } => Armed::Joint {
                    t: *t_s,
                    joint: joint_index(joint, joints).map_err(UvsError::Model)?,
                    dq: true,
                    v: *rad_s,
                },
            };
            *slot = Some((a, false));
        }
        Ok(FaultInjector {
            faults: out,
            repeat: None,
            applied: 0,
        })
    }

    /// No faults.
    pub fn none() -> Self {
        FaultInjector {
            faults: [None; MAX_FAULTS],
            repeat: None,
            applied: 0,
        }
    }

    /// Whether a frame exposed at `t` misses the marker (an occlusion covers `t`).
    pub fn hidden(&self, t: f64) -> bool {
        self.faults.iter().flatten().any(|(a, _)| match *a {
            Armed::Occlusion { start, end } => start <= t + 1e-12 && t + 1e-12 < end,
            _ => false,
        })
    }

    /// The frame the controller receives at step time `t`, given the frame the camera delivered
    /// (`None`: no frame, or no marker in it).
    pub fn frame(&mut self, t: f64, delivered: Option<FaultFrame>) -> Option<FaultFrame> {
        let Some((mut tc, mut c)) = delivered else {
            let r = self.repeat.take();
            if r.is_some() {
                self.applied += 1;
            }
            return r;
        };
        let mut arm_repeat = false;
        for (a, done) in self.faults.iter_mut().flatten() {
            if *done {
                continue;
            }
            match *a {
                Armed::Outlier { t: ts, offset } if tc + 1e-12 >= ts => {
                    c.iter_mut().for_each(|p| *p += offset);
                }
                Armed::Repeat { t: ts } if t + 1e-12 >= ts => arm_repeat = true,
                Armed::Future { t: ts, ahead } if t + 1e-12 >= ts => tc = t + ahead,
                _ => continue,
            }
            *done = true;
            self.applied += 1;
        }
        if arm_repeat {
            self.repeat = Some((tc, c));
        }
        Some((tc, c))
    }

    /// Corrupts the joint sample of the control step at `t` (the measurement only).
    pub fn joints(&mut self, t: f64, q: &mut [f64], dq: &mut [f64]) {
        for (a, done) in self.faults.iter_mut().flatten() {
            if let Armed::Joint {
                t: ts,
                joint,
                dq: vel,
                v,
            } = *a
            {
                if !*done && t + 1e-12 >= ts {
                    let target = if vel { &mut *dq } else { &mut *q };
                    if let Some(x) = target.get_mut(joint) {
                        *x += v;
                    }
                    *done = true;
                    self.applied += 1;
                }
            }
        }
    }

    /// Faults applied so far (an occlusion is not counted: it acts on exposures).
    pub fn applied(&self) -> u64 {
        self.applied
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sq(x: f64) -> [Vector2<f64>; 4] {
        [
            Vector2::new(x, 0.0),
            Vector2::new(x + 1.0, 0.0),
            Vector2::new(x + 1.0, 1.0),
            Vector2::new(x, 1.0),
        ]
    }

    fn names() -> Vec<String> {
        ["a", "b"].iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn each_fault_acts_once_where_documented() {
        let f = vec![
            FaultConfig::Occlusion {
                start_s: 1.0,
                duration_s: 0.5,
            },
            FaultConfig::Outlier {
                t_s: 2.0,
                offset_px: [300.0, -10.0],
            },
            FaultConfig::RepeatFrame { t_s: 3.0 },
            FaultConfig::FutureFrame {
                t_s: 4.0,
                ahead_s: 0.25,
            },
            FaultConfig::WildJoint {
                t_s: 5.0,
                joint: JointRef::Name("b".into()),
                offset_rad: 3.0,
            },
            FaultConfig::VelocitySpike {
                t_s: 5.5,
                joint: JointRef::Index(0),
                rad_s: 1000.0,
            },
        ];
        let mut inj = FaultInjector::new(&f, &names()).unwrap();
        assert!(!inj.hidden(0.999) && inj.hidden(1.0) && inj.hidden(1.499) && !inj.hidden(1.5));
        // outlier: the first frame captured at/after 2 s, once
        assert_eq!(inj.frame(2.01, Some((1.99, sq(0.0)))).unwrap().1, sq(0.0));
        let (tc, c) = inj.frame(2.05, Some((2.0, sq(0.0)))).unwrap();
        assert_eq!(tc, 2.0);
        assert_eq!(c[0], Vector2::new(300.0, -10.0));
        assert_eq!(inj.frame(2.1, Some((2.05, sq(0.0)))).unwrap().1, sq(0.0));
        // repeat: the frame delivered at/after 3 s comes again on the next step without a frame
        assert!(inj.frame(2.999, None).is_none());
        assert_eq!(inj.frame(3.0, Some((2.97, sq(1.0)))), Some((2.97, sq(1.0))));
        assert_eq!(inj.frame(3.001, None), Some((2.97, sq(1.0))));
        assert!(inj.frame(3.002, None).is_none());
        // future: one frame stamped t + ahead_s
        assert_eq!(inj.frame(4.0, Some((3.98, sq(2.0)))).unwrap().0, 4.25);
        assert_eq!(inj.frame(4.1, Some((4.08, sq(2.0)))).unwrap().0, 4.08);
        // joints: one step each
        let (mut q, mut dq) = ([0.0; 2], [0.0; 2]);
        inj.joints(4.999, &mut q, &mut dq);
        assert_eq!((q, dq), ([0.0; 2], [0.0; 2]));
        inj.joints(5.0, &mut q, &mut dq);
        assert_eq!((q, dq), ([0.0, 3.0], [0.0; 2]));
        let (mut q, mut dq) = ([0.0; 2], [0.0; 2]);
        inj.joints(5.6, &mut q, &mut dq);
        assert_eq!((q, dq), ([0.0; 2], [1000.0, 0.0]));
        inj.joints(5.7, &mut q, &mut dq);
        assert_eq!((q, dq), ([0.0; 2], [1000.0, 0.0]));
        assert_eq!(inj.applied(), 6);
    }

    #[test]
    fn bad_faults_name_their_key() {
        let e = |f: FaultConfig| FaultInjector::new(&[f], &names()).unwrap_err().to_string();
        assert!(e(FaultConfig::Occlusion {
            start_s: 1.0,
            duration_s: 0.0
        })
        .contains("faults[0].duration_s"));
        assert!(e(FaultConfig::RepeatFrame { t_s: -1.0 }).contains("faults[0].t_s"));
        assert!(e(FaultConfig::FutureFrame {
            t_s: 1.0,
            ahead_s: f64::NAN
        })
        .contains("faults[0].ahead_s"));
        let msg = e(FaultConfig::WildJoint {
            t_s: 1.0,
            joint: JointRef::Name("c".into()),
            offset_rad: 1.0,
        });
        assert!(
            msg.contains("faults[0].joint") && msg.contains("a, b"),
            "{msg}"
        );
        assert!(e(FaultConfig::VelocitySpike {
            t_s: 1.0,
            joint: JointRef::Index(2),
            rad_s: 1.0
        })
        .contains("out of range"));
    }
}
