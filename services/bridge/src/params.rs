//! The bridge's parameters (a TOML file; every key optional) and their validation.

use std::time::Duration;

use serde::{Deserialize, Serialize};
use wmra_bus::{ParamsError, ServiceParams};
use wmra_model::chain::Chain;

use crate::telemetry::TelemetrySettings;

/// Bridge parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Log every Nth plant step to Rerun (decimation); the first step seen and the last step of
    /// the run are always logged. Default 10: a 1 kHz plant (dt = 1 ms) is logged at 100 Hz of
    /// sim time. 1..=1_000_000. The JSONL recording always has every step.
    pub every: u64,
    /// Logged steps per segment of the tool trail (the tail re-logged at each logged step
    /// holds at most this many points). 2..=100_000.
    pub trail_segment: usize,
    /// Logged steps whose link poses and plot values are sent to Rerun together, one chunk
    /// per entity (`send_columns`); only the chunking changes, not the data. 1..=100_000.
    pub column_batch: usize,
    /// Wall seconds after which a partial batch is sent anyway: the latency of a live viewer.
    /// (0, 60].
    pub live_interval: f64,
    /// Samples of a planned path drawn in Cartesian space. 2..=100_000.
    pub plan_samples: usize,
    /// Log the workspace point sets of the model core (static).
    pub workspace: bool,
    /// Show the workspace point sets in the 3D view from the start. Default false: they are
    /// logged (with `workspace`) but switched off in the default layout, where they would hide
    /// the arm; the eye icon of `world/workspace` in the blueprint panel shows them.
    pub show_workspace: bool,
    /// Messages queued for the Rerun logging thread before the receive path waits. 1..=1_000_000.
    pub queue: usize,
    /// Wall seconds to wait, after ClockStatus FINISHED, for states or torques still on their
    /// way, counted from the last one received; then the missing steps are reported and the
    /// run ends. [0, 3600].
    pub finish_timeout: f64,
    /// Wall seconds to keep listening once every line through the FINISHED step is written,
    /// for the Events that follow (the plant's `run_finished`). [0, 3600].
    pub linger: f64,
    /// Wall seconds to wait at start for the planners' plan history (a late-joining bridge
    /// draws the paths already planned). 0 disables the query. [0, 3600].
    pub history_timeout: f64,
    /// Wall seconds to wait for the Rerun sink when flushing at the end. [0, 3600].
    pub flush_timeout: f64,
    /// Wall seconds a full Rerun queue may hold up the receive path; beyond, the sink counts as
    /// stuck and Rerun data is dropped (counted, reported) until it takes data again. The JSONL
    /// recording is never affected. [0, 3600].
    pub stall_timeout: f64,
    /// Incomplete steps held in memory before the oldest is given up as a gap. 16..=10_000_000.
    pub max_pending_steps: usize,
    /// Accept a JSONL record that does not start at step 0 (a recorder started after the
    /// run). Default false: such a record, like one with a gap, is a failure (an Event
    /// `record_incomplete` and a non-zero exit).
    pub allow_late_start: bool,
    /// Append to an existing `--record` file after its last complete line (a torn last line is
    /// cut), fetching the steps missed from the plant's `state/history` (`--append`): a
    /// restarted bridge continues its record with no gap and no doubled step. Without a file,
    /// one is created. Default false: the file is truncated.
    pub append: bool,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            every: 10,
            trail_segment: 200,
            column_batch: 200,
            live_interval: 0.1,
            plan_samples: 200,
            workspace: true,
            show_workspace: false,
            queue: 1024,
            finish_timeout: 2.0,
            linger: 0.2,
            history_timeout: 1.0,
            flush_timeout: 10.0,
            stall_timeout: 10.0,
            max_pending_steps: 100_000,
            allow_late_start: false,
            append: false,
        }
    }
}

fn bad(field: &str, value: impl std::fmt::Display, bound: &str) -> ParamsError {
    Params::invalid(field, value, bound)
}

fn in_range<T: PartialOrd + std::fmt::Display + Copy>(
    field: &str,
    v: T,
    min: T,
    max: T,
) -> Result<(), ParamsError> {
    if v >= min && v <= max {
        Ok(())
    } else {
        Err(bad(field, v, &format!("in [{min}, {max}]")))
    }
}

fn seconds(field: &str, v: f64) -> Result<(), ParamsError> {
    if v.is_finite() && (0.0..=3600.0).contains(&v) {
        Ok(())
    } else {
        Err(bad(field, v, "a finite number of seconds in [0, 3600]"))
    }
}

impl ServiceParams for Params {
    const SERVICE: &'static str = "bridge";

    /// Check every bound; the error names the key, its value and the bound.
    fn validate(&self, _model: &Chain) -> Result<(), ParamsError> {
        in_range("every", self.every, 1, 1_000_000)?;
        in_range("trail_segment", self.trail_segment, 2, 100_000)?;
        in_range("column_batch", self.column_batch, 1, 100_000)?;
        if !(self.live_interval > 0.0 && self.live_interval <= 60.0) {
            return Err(bad(
                "live_interval",
                self.live_interval,
                "a number of seconds in (0, 60]",
            ));
        }
        in_range("plan_samples", self.plan_samples, 2, 100_000)?;
        in_range("queue", self.queue, 1, 1_000_000)?;
        seconds("finish_timeout", self.finish_timeout)?;
        seconds("linger", self.linger)?;
        seconds("history_timeout", self.history_timeout)?;
        seconds("flush_timeout", self.flush_timeout)?;
        seconds("stall_timeout", self.stall_timeout)?;
        in_range("max_pending_steps", self.max_pending_steps, 16, 10_000_000)?;
        Ok(())
    }
}

impl Params {
    /// The telemetry's part.
    pub fn telemetry(&self) -> TelemetrySettings {
        TelemetrySettings {
            trail_segment: self.trail_segment,
            column_batch: self.column_batch,
            live_interval: Duration::from_secs_f64(self.live_interval),
            plan_samples: self.plan_samples,
            workspace: self.workspace,
            show_workspace: self.show_workspace,
            flush_timeout: Duration::from_secs_f64(self.flush_timeout),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_files_override() {
        let m = Chain::default();
        Params::default().validate(&m).expect("valid");
        let p = Params::from_toml_str("every = 1\nworkspace = false\n", &m).expect("parses");
        assert_eq!(p.every, 1);
        assert!(!p.workspace);
        assert_eq!(p.plan_samples, Params::default().plan_samples);
    }

    #[test]
    fn errors_name_the_field_and_bound() {
        let p = Params {
            every: 0,
            ..Params::default()
        };
        let m = Chain::default();
        let e = p.validate(&m).expect_err("every = 0");
        assert!(e.to_string().contains("every = 0"), "{e}");
        assert!(e.to_string().contains("[1, 1000000]"), "{e}");
        let p = Params {
            finish_timeout: f64::NAN,
            ..Params::default()
        };
        assert!(p
            .validate(&m)
            .expect_err("nan")
            .to_string()
            .contains("finish_timeout"));
        let e = Params::parse("evry = 3").expect_err("unknown key");
        assert!(e.to_string().contains("evry"), "{e}");
    }
}
