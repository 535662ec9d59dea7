//! The one table of Zenoh key expressions. Every key is namespaced by a run id so that
//! several runs can share a Zenoh network: `wmra/<run>/<topic>`.
//!
//! Data flows one way: client → plant → planner → dynamics → plant.
//!
//! | key                              | message        | publisher        | subscribers                 |
//! |----------------------------------|----------------|------------------|-----------------------------|
//! | `wmra/<run>/goal`                | Goal           | clients, `wmra goal` | plant (admits)          |
//! | `wmra/<run>/admission/<planner>` | Admission      | plant (each admitted goal, with its state) | that planner, bridge |
//! | `wmra/<run>/plan/<name>`         | PlanResult     | planner `<name>` (its own key only: `header.source` = `planner/<name>`) | dynamics, bridge (`plan/*`) |
//! | `wmra/<run>/plan/history/<name>` | PlanResult*    | planner queryable| dynamics (new epoch, restart), bridge (late join) |
//! | `wmra/<run>/planners/<name>`     | PlannerInfo    | planner queryable| `wmra planners` (discovery) |
//! | `wmra/<run>/state`               | JointState     | plant            | dynamics (the lockstep: never dropped) |
//! | `wmra/<run>/state/history`       | StateHistory*  | plant queryable  | bridge (restart, reconnect, a gap: what it missed) |
//! | `wmra/<run>/torque`              | TorqueCommand  | dynamics         | plant (never dropped)       |
//! | `wmra/<run>/record/state`        | JointState     | plant (each state again, droppable) | bridge   |
//! | `wmra/<run>/record/torque`       | TorqueCommand  | dynamics (each command again, droppable) | bridge |
//! | `wmra/<run>/event/<role>`        | Event          | each role on its own key (`header.source` = `<role>/<instance>`) | bridge, `wmra goal`, `wmra run` (`event/*`) |
//! | `wmra/<run>/clock`               | ClockStatus    | plant            | bridge, `wmra goal`, `wmra run` |
//! | `wmra/<run>/control`             | ClockControl   | operators        | plant                       |
//! | `wmra/<run>/alive/<service>/<instance>` | liveliness token | every service | plant, `wmra run`   |
//! | `wmra/<run>/bench/ping`, `.../pong` | raw bytes | `wmra bench lockstep` and its echo | each other |

/// Event codes one service acts on when another says them.
pub mod code {
    /// The bridge holds every step of a finished run (its record is complete): the plant,
    /// waiting for its recorder (`wait_for`), serves its step history until it hears this of
    /// the run's epoch on `event/bridge`, at most `history_linger`.
    pub const RECORD_COMPLETE: &str = "record_complete";
}

/// Run ids used when none is given.
pub const DEFAULT_RUN: &str = "default";

/// Service names, as used in liveliness tokens and event sources.
pub mod service {
    /// The planner service.
    pub const PLANNER: &str = "planner";
    /// The dynamics (controller) service.
    pub const DYNAMICS: &str = "dynamics";
    /// The plant (integrator, clock owner).
    pub const PLANT: &str = "plant";
    /// The bridge (recorder, Rerun).
    pub const BRIDGE: &str = "bridge";
    /// Command-line clients (`wmra goal`, `wmra run`).
    pub const CLI: &str = "cli";
}

/// A run id was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("run id {value:?} is invalid: must be 1..=64 characters of [A-Za-z0-9_-]")]
pub struct InvalidName {
    /// The refused value.
    pub value: String,
}

/// Check a run id or instance name: 1..=64 characters of `[A-Za-z0-9_-]` (no `/`, `*`, `$`,
/// which are special in key expressions).
pub fn validate_name(value: &str) -> Result<(), InvalidName> {
    let ok = !value.is_empty()
        && value.len() <= 64
        && value
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if ok {
        Ok(())
    } else {
        Err(InvalidName {
            value: value.to_string(),
        })
    }
}

/// True when `key` is a key expression with wildcards (`*`, `**`, `$*`) rather than one
/// concrete key.
pub fn is_wildcard(key: &str) -> bool {
    key.contains('*')
}

/// The run's topics a user may name (a fault script's `corrupt` target, a storm's key), in
/// the table's order: each maps to one key of [`Topics::named`] (`event`: the plant's Events,
/// `event/plant`).
pub const NAMED: [&str; 7] = [
    "state",
    "torque",
    "plan/default",
    "goal",
    "event",
    "clock",
    "admission/default",
];

/// A topic name that is not in [`NAMED`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("no topic {name:?}: one of {NAMED:?}")]
pub struct UnknownTopic {
    /// The name given.
    pub name: String,
}

/// All key expressions of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    run: String,
}

impl Topics {
    /// Keys for run `run` (validated).
    pub fn new(run: &str) -> Result<Self, InvalidName> {
        validate_name(run)?;
        Ok(Self {
            run: run.to_string(),
        })
    }
    /// The run id.
    pub fn run(&self) -> &str {
        &self.run
    }
    /// The key of the topic named `name` (one of [`NAMED`]).
    pub fn named(&self, name: &str) -> Result<String, UnknownTopic> {
        Ok(match name {
            "state" => self.state(),
            "torque" => self.torque(),
            "plan/default" => self.plan("default"),
            "goal" => self.goal(),
            "event" => self.event_from(service::PLANT),
            "clock" => self.clock(),
            "admission/default" => self.admission("default"),
            other => {
                return Err(UnknownTopic {
                    name: other.to_string(),
                })
            }
        })
    }
    fn key(&self, topic: &str) -> String {
        format!("wmra/{}/{}", self.run, topic)
    }
    /// Goals (clients → plant).
    pub fn goal(&self) -> String {
        self.key("goal")
    }
    /// Admissions of goals addressed to `planner` (plant → that planner).
    pub fn admission(&self, planner: &str) -> String {
        self.key(&format!("admission/{planner}"))
    }
    /// Selector for every planner's admissions (the bridge draws the goals from them).
    pub fn admission_all(&self) -> String {
        self.key("admission/*")
    }
    /// Planner `planner`'s results: only it puts here (`header.source` = `planner/<planner>`;
    /// in the secured deployment the router lets only its identity put on this key).
    pub fn plan(&self, planner: &str) -> String {
        self.key(&format!("plan/{planner}"))
    }
    /// Every planner's results (`plan/*`; the histories, one level down, are not matched).
    pub fn plan_all(&self) -> String {
        self.key("plan/*")
    }
    /// Queryable holding a planner's plan results of this run.
    pub fn plan_history(&self, planner: &str) -> String {
        self.key(&format!("plan/history/{planner}"))
    }
    /// Queryable describing a planner (what it accepts).
    pub fn planner_info(&self, planner: &str) -> String {
        self.key(&format!("planners/{planner}"))
    }
    /// Selector for every planner's description.
    pub fn planner_info_all(&self) -> String {
        self.key("planners/*")
    }
    /// Selector for every planner's plan history.
    pub fn plan_history_all(&self) -> String {
        self.key("plan/history/*")
    }
    /// Joint states.
    pub fn state(&self) -> String {
        self.key("state")
    }
    /// Queryable holding the plant's recent steps (selector parameter `from=<step>`).
    pub fn state_history(&self) -> String {
        self.key("state/history")
    }
    /// Torque commands.
    pub fn torque(&self) -> String {
        self.key("torque")
    }
    /// The recorder's copy of every joint state: published under congestion control `Drop`,
    /// so a recorder that is slow or cut off never holds up the step (it fills any gap from
    /// [`Topics::state_history`]).
    pub fn record_state(&self) -> String {
        self.key("record/state")
    }
    /// The recorder's copy of every torque command (droppable, as [`Topics::record_state`]).
    pub fn record_torque(&self) -> String {
        self.key("record/torque")
    }
    /// Every role's Events (`event/*`): what a listener subscribes to.
    pub fn event(&self) -> String {
        self.key("event/*")
    }
    /// The Events of `role` ([`service`]): only that role puts here (`header.source` =
    /// `<role>/<instance>`; in the secured deployment the router lets only its identities put
    /// on this key), so an Event in the plant's name comes from the plant.
    pub fn event_from(&self, role: &str) -> String {
        self.key(&format!("event/{role}"))
    }
    /// Clock status.
    pub fn clock(&self) -> String {
        self.key("clock")
    }
    /// Clock control.
    pub fn control(&self) -> String {
        self.key("control")
    }
    /// Benchmark: the raw round-trip probe's outbound key (`wmra bench lockstep`).
    pub fn bench_ping(&self) -> String {
        self.key("bench/ping")
    }
    /// Benchmark: the raw round-trip probe's return key.
    pub fn bench_pong(&self) -> String {
        self.key("bench/pong")
    }
    /// Liveliness token of one service instance.
    pub fn alive(&self, service: &str, instance: &str) -> String {
        self.key(&format!("alive/{service}/{instance}"))
    }
    /// Liveliness selector for every instance of a service.
    pub fn alive_any(&self, service: &str) -> String {
        self.key(&format!("alive/{service}/*"))
    }
    /// Liveliness selector for every service of the run.
    pub fn alive_all(&self) -> String {
        self.key("alive/**")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_namespaced_by_run() {
        let t = Topics::new("r1").expect("valid");
        assert_eq!(t.state(), "wmra/r1/state");
        assert_eq!(t.alive("plant", "main"), "wmra/r1/alive/plant/main");
        assert_eq!(t.plan_history_all(), "wmra/r1/plan/history/*");
        assert_eq!(t.plan("torque"), "wmra/r1/plan/torque");
        assert_eq!(t.plan_all(), "wmra/r1/plan/*");
        assert_eq!(t.admission("line"), "wmra/r1/admission/line");
    }

    #[test]
    fn bad_run_ids_are_refused() {
        for bad in ["", "a/b", "x*", "$y", &"z".repeat(65), "sp ace"] {
            assert!(Topics::new(bad).is_err(), "{bad:?}");
        }
    }
}
