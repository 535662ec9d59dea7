//! Deterministic fault injection: the fault script of `wmra run --faults FILE.toml` and
//! `wmra chaos`, parsed and scheduled by sim step. Pure: no I/O, no clock; the seed alone picks
//! the steps of faults given a range and the bytes of corrupt payloads, so the same file gives
//! the same schedule.
//!
//! ```toml
//! seed = 7
//! [[fault]]
//! kind = "drop"        # drop | delay | corrupt | kill | pause
//! target = "state"     # drop, delay: state | torque; corrupt: a topic; kill, pause: a service
//! steps = [100, 900]   # or step = 120
//! count = 2            # faults of this entry, each at its own step (default 1)
//! ms = 200             # delay: 1..=60000; pause: 1..=600000; kill: down time, 0..=600000
//! ```
//!
//! Who executes what: the plant drops or delays its own publication of `JointState k`, or
//! the first `TorqueCommand k` it receives ([`Fault::plant_side`]); the driver (`wmra run`'s
//! embedded services, `wmra chaos`'s processes) publishes corrupt payloads, kills and
//! restarts services, and pauses them. Every fault becomes an Event `fault_injected`. In
//! lockstep none of them changes the record: a dropped message is re-sent, a restarted
//! service answers as the one it replaces.

use rand::{Rng, SeedableRng};
use serde::Deserialize;

/// Most faults in one script.
pub const MAX_FAULTS: usize = 10_000;
/// Largest step a fault may name.
pub const MAX_STEP: u64 = 1_000_000_000;

/// A fault script was refused: the field and the bound.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultError {
    /// The TOML did not parse (unknown key, wrong type).
    #[error("fault script: {0}")]
    Parse(String),
    /// A value is outside its bound.
    #[error("fault script: {field} = {value} is invalid: must be {bound}")]
    Invalid {
        /// The field, e.g. `fault[2].ms`.
        field: String,
        /// Its value.
        value: String,
        /// The bound.
        bound: String,
    },
}

fn invalid(field: String, value: impl std::fmt::Display, bound: &str) -> FaultError {
    FaultError::Invalid {
        field,
        value: value.to_string(),
        bound: bound.to_string(),
    }
}

/// The services a kill or pause may name.
pub const SERVICES: [&str; 4] = ["plant", "planner", "dynamics", "bridge"];
/// The topics a corrupt payload may go to: the run's named topics.
pub const TOPICS: [&str; 7] = wmra_proto::topics::NAMED;

/// What a scheduled fault does.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Kind {
    /// The plant drops its first publication of `JointState step` (it re-sends it after
    /// `peer_timeout`).
    DropState,
    /// The plant ignores the first `TorqueCommand step` it receives (and re-sends the state).
    DropTorque,
    /// The plant publishes `JointState step` this many ms late.
    DelayState(u64),
    /// The plant holds the accepted `TorqueCommand step` this many ms before integrating.
    DelayTorque(u64),
    /// The driver publishes these bytes (never a valid message) on the topic.
    Corrupt {
        /// Topic, as in [`TOPICS`].
        topic: String,
        /// The payload.
        bytes: Vec<u8>,
    },
    /// The driver kills the service (SIGKILL, or aborts its task) and restarts it after
    /// `down_ms`.
    Kill {
        /// Service, as in [`SERVICES`].
        service: String,
        /// Down time, ms.
        down_ms: u64,
    },
    /// The driver pauses the service (SIGSTOP / a held task) for this many ms.
    Pause {
        /// Service.
        service: String,
        /// ms.
        ms: u64,
    },
}

/// One scheduled fault.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Fault {
    /// Its index in the schedule (order of steps, then of the file).
    pub index: usize,
    /// The sim step it happens at.
    pub step: u64,
    /// What it does.
    pub kind: Kind,
}

impl Fault {
    /// True for the faults the plant executes itself.
    pub fn plant_side(&self) -> bool {
        matches!(
            self.kind,
            Kind::DropState | Kind::DropTorque | Kind::DelayState(_) | Kind::DelayTorque(_)
        )
    }

    /// One line saying what it is (the Event's message).
    pub fn describe(&self) -> String {
        let what = match &self.kind {
            Kind::DropState => "drop the first JointState".to_string(),
            Kind::DropTorque => "drop the first TorqueCommand".to_string(),
            Kind::DelayState(ms) => format!("delay the JointState by {ms} ms"),
            Kind::DelayTorque(ms) => format!("delay the TorqueCommand by {ms} ms"),
            Kind::Corrupt { topic, bytes } => {
                format!("publish {} corrupt bytes on {topic}", bytes.len())
            }
            Kind::Kill { service, down_ms } => {
                format!("kill {service} and restart it after {down_ms} ms")
            }
            Kind::Pause { service, ms } => format!("pause {service} for {ms} ms"),
        };
        format!("fault {} at step {}: {what}", self.index, self.step)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    seed: u64,
    #[serde(default)]
    fault: Vec<Entry>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    kind: String,
    target: String,
    step: Option<u64>,
    steps: Option<[u64; 2]>,
    count: Option<usize>,
    ms: Option<u64>,
}

/// A parsed fault script.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FaultScript {
    /// The seed.
    pub seed: u64,
    /// The faults, in schedule order.
    pub faults: Vec<Fault>,
}

impl FaultScript {
    /// Parse and schedule TOML text; the error names the field and its bound.
    pub fn parse(text: &str) -> Result<Self, FaultError> {
        let file: File = toml::from_str(text).map_err(|e| FaultError::Parse(e.to_string()))?;
        let mut rng = rand::rngs::StdRng::seed_from_u64(file.seed);
        let mut faults = Vec::new();
        for (i, e) in file.fault.iter().enumerate() {
            let f = |name: &str| format!("fault[{i}].{name}");
            let count = e.count.unwrap_or(1);
            if !(1..=MAX_FAULTS).contains(&count) {
                return Err(invalid(f("count"), count, "in 1..=10000"));
            }
            if faults.len() + count > MAX_FAULTS {
                return Err(invalid(
                    "fault (total count)".into(),
                    faults.len() + count,
                    "at most 10000 faults",
                ));
            }
            let (lo, hi) = match (e.step, e.steps) {
                (Some(s), None) => (s, s),
                (None, Some([a, b])) => (a, b),
                _ => {
                    return Err(invalid(
                        f("step"),
                        "missing or given with steps",
                        "exactly one of step = K or steps = [LO, HI]",
                    ))
                }
            };
            if lo > hi || hi > MAX_STEP {
                return Err(invalid(
                    f(if e.step.is_some() { "step" } else { "steps" }),
                    format!("[{lo}, {hi}]"),
                    "LO <= HI <= 1000000000",
                ));
            }
            let ms = |lo_ms: u64, hi_ms: u64, default: Option<u64>| {
                let v = e
                    .ms
                    .or(default)
                    .ok_or_else(|| invalid(f("ms"), "missing", &format!("in {lo_ms}..={hi_ms}")))?;
                if (lo_ms..=hi_ms).contains(&v) {
                    Ok(v)
                } else {
                    Err(invalid(f("ms"), v, &format!("in {lo_ms}..={hi_ms}")))
                }
            };
            let target = e.target.as_str();
            let bad_target = |bound: &str| invalid(f("target"), format!("{target:?}"), bound);
            for _ in 0..count {
                let step = rng.random_range(lo..=hi);
                let kind = match (e.kind.as_str(), target) {
                    ("drop", "state") => Kind::DropState,
                    ("drop", "torque") => Kind::DropTorque,
                    ("drop", _) => return Err(bad_target("\"state\" or \"torque\"")),
                    ("delay", "state") => Kind::DelayState(ms(1, 60_000, None)?),
                    ("delay", "torque") => Kind::DelayTorque(ms(1, 60_000, None)?),
                    ("delay", _) => return Err(bad_target("\"state\" or \"torque\"")),
                    ("corrupt", t) if TOPICS.contains(&t) => {
                        let n = rng.random_range(1..=64usize);
                        let mut bytes: Vec<u8> = (0..n).map(|_| rng.random()).collect();
                        // Field 31 with wire type 7, which does not exist: never decodes.
                        bytes.insert(0, 0xff);
                        Kind::Corrupt {
                            topic: t.to_string(),
                            bytes,
                        }
                    }
                    ("corrupt", _) => return Err(bad_target(&format!("one of {TOPICS:?}"))),
                    ("kill", s) if SERVICES.contains(&s) => Kind::Kill {
                        service: s.to_string(),
                        down_ms: ms(0, 600_000, Some(0))?,
                    },
                    ("pause", s) if SERVICES.contains(&s) => Kind::Pause {
                        service: s.to_string(),
                        ms: ms(1, 600_000, None)?,
                    },
                    ("kill" | "pause", _) => {
                        return Err(bad_target(&format!("one of {SERVICES:?}")))
                    }
                    (k, _) => {
                        return Err(invalid(
                            f("kind"),
                            format!("{k:?}"),
                            "one of \"drop\", \"delay\", \"corrupt\", \"kill\", \"pause\"",
                        ))
                    }
                };
                faults.push(Fault {
                    index: 0,
                    step,
                    kind,
                });
            }
        }
        // Stable: faults at one step keep the file's order.
        faults.sort_by_key(|f| f.step);
        for (i, f) in faults.iter_mut().enumerate() {
            f.index = i;
        }
        Ok(Self {
            seed: file.seed,
            faults,
        })
    }

    /// Read and parse a file (the error names it).
    pub fn load(path: &std::path::Path) -> Result<Self, FaultError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| FaultError::Parse(format!("{}: {e}", path.display())))?;
        Self::parse(&text).map_err(|e| match e {
            FaultError::Parse(m) => FaultError::Parse(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    /// The faults the plant executes.
    pub fn plant_side(&self) -> Vec<Fault> {
        self.faults
            .iter()
            .filter(|f| f.plant_side())
            .cloned()
            .collect()
    }

    /// The faults the driver executes.
    pub fn driver_side(&self) -> Vec<Fault> {
        self.faults
            .iter()
            .filter(|f| !f.plant_side())
            .cloned()
            .collect()
    }
}

/// The plant's side of a schedule: which faults fire at a step, each once.
#[derive(Debug, Clone, Default)]
pub struct PlantFaults {
    pending: Vec<Fault>,
}

impl PlantFaults {
    /// The plant-side faults of `faults` (others are ignored).
    pub fn new(faults: &[Fault]) -> Self {
        Self {
            pending: faults.iter().filter(|f| f.plant_side()).cloned().collect(),
        }
    }

    /// Take the fault matching `pick` at `step`, if one is pending (each fires once).
    pub fn take(&mut self, step: u64, pick: impl Fn(&Kind) -> bool) -> Option<Fault> {
        let i = self
            .pending
            .iter()
            .position(|f| f.step == step && pick(&f.kind))?;
        Some(self.pending.remove(i))
    }

    /// Drop the faults of steps before `step` (a resumed plant past them does not replay them).
    pub fn skip_before(&mut self, step: u64) {
        self.pending.retain(|f| f.step >= step);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCRIPT: &str = r#"
seed = 11
[[fault]]
kind = "drop"
target = "state"
steps = [100, 900]
count = 3
[[fault]]
kind = "delay"
target = "torque"
step = 50
ms = 20
[[fault]]
kind = "corrupt"
target = "torque"
steps = [10, 20]
[[fault]]
kind = "kill"
target = "dynamics"
step = 400
[[fault]]
kind = "pause"
target = "bridge"
step = 300
ms = 100
"#;

    #[test]
    fn the_same_seed_gives_the_same_schedule_and_another_seed_another() {
        let a = FaultScript::parse(SCRIPT).expect("parses");
        let b = FaultScript::parse(SCRIPT).expect("parses");
        assert_eq!(a, b);
        assert_eq!(a.faults.len(), 7);
        assert!(a.faults.windows(2).all(|w| w[0].step <= w[1].step));
        assert!(a
            .faults
            .iter()
            .enumerate()
            .all(|(i, f)| f.index == i && f.step <= 900));
        let c = FaultScript::parse(&SCRIPT.replace("seed = 11", "seed = 12")).expect("parses");
        assert_ne!(a, c, "the seed picks the steps and bytes");
        assert_eq!(a.plant_side().len(), 4);
        assert_eq!(a.driver_side().len(), 3);
        for f in &a.faults {
            if let Kind::Corrupt { bytes, .. } = &f.kind {
                let r = wmra_proto::decode::<v1::TorqueCommand>(bytes);
                assert!(r.is_err(), "corrupt bytes never decode");
            }
        }
    }

    use wmra_proto::v1;

    #[test]
    fn plant_faults_fire_once_at_their_step() {
        let s = FaultScript::parse(SCRIPT).expect("parses");
        let mut p = PlantFaults::new(&s.faults);
        assert!(p.take(50, |k| matches!(k, Kind::DropState)).is_none());
        assert!(p.take(50, |k| matches!(k, Kind::DelayTorque(20))).is_some());
        assert!(p.take(50, |k| matches!(k, Kind::DelayTorque(_))).is_none());
        p.skip_before(u64::MAX);
        assert!(s.faults.iter().all(|f| p.take(f.step, |_| true).is_none()));
    }

    #[test]
    fn errors_name_the_field_and_the_bound() {
        for (text, needle) in [
            (
                "seed = 1\n[[fault]]\nkind = \"drop\"\ntarget = \"plan\"\nstep = 1",
                "fault[0].target",
            ),
            (
                "seed = 1\n[[fault]]\nkind = \"delay\"\ntarget = \"state\"\nstep = 1",
                "fault[0].ms = missing",
            ),
            (
                "seed = 1\n[[fault]]\nkind = \"delay\"\ntarget = \"state\"\nstep = 1\nms = 0",
                "in 1..=60000",
            ),
            (
                "seed = 1\n[[fault]]\nkind = \"kill\"\ntarget = \"router\"\nstep = 1",
                "one of [\"plant\"",
            ),
            (
                "seed = 1\n[[fault]]\nkind = \"melt\"\ntarget = \"plant\"\nstep = 1",
                "fault[0].kind",
            ),
            (
                "seed = 1\n[[fault]]\nkind = \"kill\"\ntarget = \"plant\"\nsteps = [9, 3]",
                "LO <= HI",
            ),
            (
                "seed = 1\n[[fault]]\nkind = \"kill\"\ntarget = \"plant\"",
                "exactly one of step",
            ),
            (
                "seed = 1\n[[fault]]\nkind = \"kill\"\ntarget = \"plant\"\nstep = 1\ncount = 0",
                "fault[0].count",
            ),
            (
                "seed = 1\n[[fault]]\nkind = \"kill\"\ntarget = \"plant\"\nstep = 1\nwhen = 3",
                "unknown field",
            ),
            (
                "[[fault]]\nkind = \"kill\"\ntarget = \"plant\"\nstep = 1",
                "seed",
            ),
        ] {
            let e = FaultScript::parse(text).expect_err(needle).to_string();
            assert!(e.contains(needle), "{needle:?} not in {e}");
        }
    }
}
