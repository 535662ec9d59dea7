//! The JSON-lines recorder: pairs each `JointState k` with the `TorqueCommand k` that answers
//! it and writes one line per plant step, in step order.
//!
//! Pure bookkeeping over an optional [`Write`]: no Zenoh, no clock. The service loop feeds it
//! checked messages ([`StateRec`], [`TorqueRec`]) in whatever order the bus delivers them.
//!
//! Rules:
//! - The first state seen fixes the first step (a bridge that joins mid-run starts there);
//!   torques for earlier steps are dropped.
//! - The torque of line `k` is the one the plant applied: `JointState k+1`'s `applied_tau`
//!   ([`Recorder::on_applied`]), with the telemetry parts of the command that matches it bit
//!   for bit, if one was heard. So a stranger's `TorqueCommand k` that arrives first is never
//!   recorded. Only where the plant says nothing — state `k+1` came without `applied_tau`
//!   (an older plant), or `k` is the run's last step ([`Recorder::finish`]) — is the first
//!   command heard for `k` recorded.
//! - Line `k` is written once it is complete and every line before it has been written; so a
//!   torque that overtakes its state, or a state `k+1` that overtakes torque `k`, only waits in
//!   memory. Only the steps not yet written are buffered.
//! - A re-sent state or torque (the plant re-sends after a timeout, the dynamics answers it
//!   again) is ignored when identical, and reported as a [`Notice`] when it differs (the one
//!   the plant applied is kept).
//! - In real-time mode the plant integrates without waiting and holds the latest torque (zero
//!   order hold); a step whose own torque never comes — a later torque or the state two steps
//!   on has arrived — is written with the torque held, i.e. the latest earlier one.
//! - [`Recorder::finish`] writes every line through the last step; lines that cannot be
//!   completed are left out and reported, never invented (lockstep).

use std::collections::BTreeMap;
use std::io::{self, Write};

use serde::{Deserialize, Serialize};

pub use crate::joints::Joints;

/// One line of the recording: the state of plant step `step` and the torque held from it to
/// the next step. Serialised exactly as `{"step":k,"t":s,"q":[dof],"qd":[dof],"tau":[dof]}`,
/// each joint vector with the model's DOF count of entries (4, or 5 with the rail); numbers
/// use the shortest representation that parses back to the same `f64` bits. A line parses
/// back only with 4 or 5 entries in each vector, the same number in all three.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LineWire")]
pub struct Line {
    /// Plant step.
    pub step: u64,
    /// Sim time of the state, s.
    pub t: f64,
    /// Joint positions `[theta1, theta2, theta3, y_b or s(, z_b)]` (rad, rad, rad, m, m).
    pub q: Joints,
    /// Joint velocities.
    pub qd: Joints,
    /// Torque command `[tau1, tau2, tau3 (N·m), F4 (N)(, F5 (N))]` held over the step.
    pub tau: Joints,
}

impl Line {
    /// The number of entries per joint vector (the model's DOF count).
    pub fn dof(&self) -> usize {
        self.q.len()
    }
}

/// A [`Line`] as read, before its vectors' lengths are checked.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LineWire {
    step: u64,
    t: f64,
    q: Joints,
    qd: Joints,
    tau: Joints,
}

impl TryFrom<LineWire> for Line {
    type Error = String;
    fn try_from(w: LineWire) -> Result<Self, String> {
        let dof = w.q.len();
        if dof != 4 && dof != 5 {
            return Err(format!(
                "q has {dof} entries, expected 4 (no rail) or 5 (with the rail)"
            ));
        }
        for (name, v) in [("qd", &w.qd), ("tau", &w.tau)] {
            if v.len() != dof {
                return Err(format!(
                    "{name} has {} entries, expected {dof} (as q)",
                    v.len()
                ));
            }
        }
        Ok(Self {
            step: w.step,
            t: w.t,
            q: w.q,
            qd: w.qd,
            tau: w.tau,
        })
    }
}

/// A checked `JointState`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateRec {
    /// Plant step.
    pub step: u64,
    /// Sim time, s.
    pub t: f64,
    /// Positions (the model's DOF count of entries).
    pub q: Joints,
    /// Velocities.
    pub qd: Joints,
    /// Tool position in frame 0, when the plant sent it.
    pub tool: Option<[f64; 3]>,
}

/// A checked `TorqueCommand` (the telemetry parts are `None` when the sender left them empty).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueRec {
    /// The step it answers.
    pub step: u64,
    /// Total command (the model's DOF count of entries).
    pub tau: Joints,
    /// Feed-forward part.
    pub feedforward: Option<Joints>,
    /// Feedback part.
    pub feedback: Option<Joints>,
    /// Reference position.
    pub q_ref: Option<Joints>,
    /// Reference velocity.
    pub qd_ref: Option<Joints>,
    /// Goal tracked (0: holding).
    pub goal_id: u64,
}

/// A completed plant step: the state and the torque held over it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// The state.
    pub state: StateRec,
    /// The torque command (for a held torque in real-time mode, the one held, with its own
    /// `step`).
    pub torque: TorqueRec,
}

impl StepRecord {
    /// The JSON line of this step.
    pub fn line(&self) -> Line {
        Line {
            step: self.state.step,
            t: self.state.t,
            q: self.state.q,
            qd: self.state.qd,
            tau: self.torque.tau,
        }
    }
}

/// Something the recorder noticed that deserves an Event.
#[derive(Debug, Clone, PartialEq)]
pub enum Notice {
    /// A re-sent state differs from the first one received for its step.
    StateConflict {
        /// The step.
        step: u64,
    },
    /// A re-sent torque differs from the first one received for its step.
    TorqueConflict {
        /// The step.
        step: u64,
    },
    /// Steps that could not be recorded (state or torque never arrived).
    Gap {
        /// First missing step.
        from: u64,
        /// Last missing step (inclusive).
        to: u64,
        /// What was missing.
        missing: &'static str,
    },
    /// A step written with the torque held from an earlier step (real-time mode).
    Held {
        /// The step.
        step: u64,
        /// The step of the torque held.
        from: u64,
    },
}

impl Notice {
    /// Machine-readable code for the Event.
    pub fn code(&self) -> &'static str {
        match self {
            Notice::StateConflict { .. } => "state_conflict",
            Notice::TorqueConflict { .. } => "torque_conflict",
            Notice::Gap { .. } => "recording_gap",
            Notice::Held { .. } => "torque_held",
        }
    }
    /// The step it refers to.
    pub fn step(&self) -> u64 {
        match self {
            Notice::StateConflict { step }
            | Notice::TorqueConflict { step }
            | Notice::Held { step, .. } => *step,
            Notice::Gap { from, .. } => *from,
        }
    }
}

impl std::fmt::Display for Notice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Notice::StateConflict { step } => write!(
                f,
                "JointState {step} was received twice with different contents; the first is recorded"
            ),
            Notice::TorqueConflict { step } => write!(
                f,
                "TorqueCommand {step} was received twice with different contents; the record keeps the torque the plant applied (JointState {}.applied_tau)",
                step + 1
            ),
            Notice::Gap { from, to, missing } => write!(
                f,
                "steps {from}..={to} are not in the recording: {missing} never arrived"
            ),
            Notice::Held { step, from } => write!(
                f,
                "step {step} recorded with the torque of step {from} (real-time zero-order hold)"
            ),
        }
    }
}

/// Most different commands kept for one step besides the first (a stranger's duplicates).
const MAX_OTHERS: usize = 4;

/// The pairing state machine and its JSONL output.
#[derive(Debug)]
pub struct Recorder<W: Write> {
    out: Option<W>,
    /// Every step below this one is done (written or reported missing). `None` before the
    /// first state.
    next: Option<u64>,
    states: BTreeMap<u64, StateRec>,
    /// The first command heard for each step.
    torques: BTreeMap<u64, TorqueRec>,
    /// Other, different commands heard for a step (at most [`MAX_OTHERS`] each).
    others: BTreeMap<u64, Vec<TorqueRec>>,
    /// The torque the plant applied over each step (`JointState k+1`'s `applied_tau`).
    applied: BTreeMap<u64, Joints>,
    /// Set by [`Recorder::finish`]: the steps through it complete with the command heard.
    final_through: Option<u64>,
    /// Steps whose torque was invalid (the plant applied its safe hold instead).
    refused: std::collections::BTreeSet<u64>,
    /// The first step completed.
    first: Option<u64>,
    /// The last step completed, kept to compare duplicates against and for the telemetry.
    last: Option<StepRecord>,
    /// The latest torque completed (zero-order hold in real-time mode).
    held: Option<TorqueRec>,
    realtime: bool,
    written: u64,
    max_pending: usize,
    notices: Vec<Notice>,
    line_buf: Vec<u8>,
}

impl<W: Write> Recorder<W> {
    /// A recorder writing to `out` (or only pairing, for the telemetry, when `None`), buffering
    /// at most `max_pending` incomplete steps before reporting the oldest as a gap.
    pub fn new(out: Option<W>, max_pending: usize) -> Self {
        Self {
            out,
            next: None,
            states: BTreeMap::new(),
            torques: BTreeMap::new(),
            others: BTreeMap::new(),
            applied: BTreeMap::new(),
            final_through: None,
            refused: std::collections::BTreeSet::new(),
            first: None,
            last: None,
            held: None,
            realtime: false,
            written: 0,
            max_pending: max_pending.max(1),
            notices: Vec::new(),
            line_buf: Vec::with_capacity(256),
        }
    }

    /// Continue a record whose lines `first..=last.step` (`lines` of them) are already
    /// written (a restarted bridge appending to its file): the next line is `last.step + 1`,
    /// and a state or torque of `last.step` that differs from the line is a conflict.
    pub fn resume_after(&mut self, first: u64, last: Line, lines: u64) {
        self.next = Some(last.step + 1);
        self.first = Some(first);
        self.written = lines;
        let torque = TorqueRec {
            step: last.step,
            tau: last.tau,
            feedforward: None,
            feedback: None,
            q_ref: None,
            qd_ref: None,
            goal_id: 0,
        };
        self.held = Some(torque);
        self.last = Some(StepRecord {
            state: StateRec {
                step: last.step,
                t: last.t,
                q: last.q,
                qd: last.qd,
                tool: None,
            },
            torque,
        });
    }

    /// Real-time mode (from `ClockStatus.mode`): allow the zero-order-hold rule.
    pub fn set_realtime(&mut self, realtime: bool) {
        self.realtime = realtime;
    }

    /// Steps completed so far (lines written when there is an output).
    pub fn steps_written(&self) -> u64 {
        self.written
    }

    /// The first step completed.
    pub fn first(&self) -> Option<u64> {
        self.first
    }

    /// The last step completed.
    pub fn last(&self) -> Option<&StepRecord> {
        self.last.as_ref()
    }

    /// The next step to be written (every earlier one is done), once a state has been seen.
    pub fn next_step(&self) -> Option<u64> {
        self.next
    }

    /// True when every step through `step` is done.
    pub fn done_through(&self, step: u64) -> bool {
        self.next.is_some_and(|n| n > step)
    }

    /// Incomplete steps held in memory.
    pub fn pending(&self) -> usize {
        self.states
            .len()
            .max(self.torques.len())
            .max(self.applied.len())
    }

    /// Notices gathered since the last call.
    pub fn take_notices(&mut self) -> Vec<Notice> {
        std::mem::take(&mut self.notices)
    }

    /// A state arrived. Completed steps are written and handed to `done`, in order.
    pub fn on_state(&mut self, s: StateRec, done: &mut impl FnMut(&StepRecord)) -> io::Result<()> {
        let next = *self.next.get_or_insert(s.step);
        if s.step < next {
            if self.last.is_some_and(|l| {
                l.state.step == s.step
                    && !(l.state.t.to_bits() == s.t.to_bits()
                        && l.state.q.same_bits(&s.q)
                        && l.state.qd.same_bits(&s.qd))
            }) {
                self.notices.push(Notice::StateConflict { step: s.step });
            }
            return Ok(());
        }
        match self.states.get(&s.step) {
            Some(old) if *old != s => self.notices.push(Notice::StateConflict { step: s.step }),
            Some(_) => {}
            None => {
                self.states.insert(s.step, s);
            }
        }
        // Torques for steps before the first state belong to states this bridge never saw.
        if self.written == 0 {
            self.torques = self.torques.split_off(&next);
            self.others = self.others.split_off(&next);
            self.applied = self.applied.split_off(&next);
        }
        self.drain(done)
    }

    /// A torque arrived. Completed steps are written and handed to `done`, in order.
    pub fn on_torque(
        &mut self,
        t: TorqueRec,
        done: &mut impl FnMut(&StepRecord),
    ) -> io::Result<()> {
        if let Some(next) = self.next {
            if t.step < next {
                // Only the torque itself can conflict: a step filled from the plant's
                // `applied_tau` has no telemetry parts, and the command arriving later is fine.
                if self
                    .last
                    .is_some_and(|l| l.torque.step == t.step && l.torque.tau != t.tau)
                {
                    self.notices.push(Notice::TorqueConflict { step: t.step });
                }
                return Ok(());
            }
        }
        match self.torques.get(&t.step) {
            Some(old) if *old != t => {
                self.notices.push(Notice::TorqueConflict { step: t.step });
                let others = self.others.entry(t.step).or_default();
                if others.len() < MAX_OTHERS && !others.contains(&t) {
                    others.push(t);
                }
            }
            Some(_) => {}
            None => {
                self.torques.insert(t.step, t);
            }
        }
        self.drain(done)
    }

    /// The plant's own account of the torque it held over step `k` (`JointState k+1`'s
    /// `applied_tau`; hand it in before that state): the torque line `k` records, with the
    /// telemetry parts of the command that matches it, when one was heard. It also fills step
    /// `k` when the dynamics service's command never reached the bridge (a killed dynamics
    /// process, a refused NaN command).
    pub fn on_applied(
        &mut self,
        k: u64,
        tau: Joints,
        done: &mut impl FnMut(&StepRecord),
    ) -> io::Result<()> {
        if self.next.is_some_and(|n| k < n) {
            return Ok(());
        }
        self.applied.entry(k).or_insert(tau);
        self.drain(done)
    }

    /// The torque of step `k` once it can be decided: the applied one (with the matching
    /// command's parts), else the first command heard where the plant says nothing.
    fn torque_of(&self, k: u64) -> Option<TorqueRec> {
        if let Some(applied) = self.applied.get(&k) {
            let heard = self
                .torques
                .get(&k)
                .into_iter()
                .chain(self.others.get(&k).into_iter().flatten())
                .find(|c| c.tau.same_bits(applied));
            if let Some(c) = heard {
                return Some(*c);
            }
            // The plant's state `k + 1` may overtake the command it answered (they come from
            // two services): wait for the command's telemetry parts until it cannot come any
            // more — it was refused, a later command (same publisher, in order) or state
            // `k + 2` arrived, or the run is finished.
            let not_coming = self.refused.contains(&k)
                || self.torques.range(k + 1..).next().is_some()
                || self.states.contains_key(&(k + 2))
                || self.final_through.is_some_and(|t| k <= t);
            if !not_coming {
                return None;
            }
            return Some(TorqueRec {
                step: k,
                tau: *applied,
                feedforward: None,
                feedback: None,
                q_ref: None,
                qd_ref: None,
                goal_id: 0,
            });
        }
        let plant_silent =
            self.states.contains_key(&(k + 1)) || self.final_through.is_some_and(|t| k <= t);
        if plant_silent {
            return self.torques.get(&k).copied();
        }
        None
    }

    /// The torque of step `k` arrived but is invalid (not the model's DOF count of finite
    /// numbers): the plant refuses
    /// it too and applies its safe hold, which `JointState k+1`'s `applied_tau` then carries
    /// ([`Recorder::on_applied`]); without it (an older plant) step `k` is given up and
    /// reported once the state of step `k + 1` shows the plant moved on. (A finite torque the
    /// plant finds absurd is not refused here: the plant's `applied_tau` says it held the safe
    /// hold instead, and that is recorded.)
    pub fn on_refused(&mut self, k: u64, done: &mut impl FnMut(&StepRecord)) -> io::Result<()> {
        // Already done, or a valid torque came first (the first one counts, as at the plant).
        if self.next.is_some_and(|n| k < n) || self.torques.contains_key(&k) {
            return Ok(());
        }
        self.refused.insert(k);
        if self.refused.len() > self.max_pending {
            self.refused.pop_first();
        }
        self.drain(done)
    }

    /// Write every step through `through` that can be written, reporting the rest as gaps, and
    /// flush. Steps after `through` stay buffered. (The last step has no next state to say what
    /// the plant applied: its line keeps the command heard.)
    pub fn finish(&mut self, through: u64, done: &mut impl FnMut(&StepRecord)) -> io::Result<()> {
        self.final_through = Some(self.final_through.map_or(through, |t| t.max(through)));
        self.drain(done)?;
        while self.next.is_some_and(|n| n <= through) {
            if !self.skip_gap(Some(through), done)? {
                break;
            }
        }
        self.flush()
    }

    /// The run FINISHED at step `through`: no state follows it, so its torque is the command
    /// heard (or the one the plant's history says it held). Writes what is complete now, and
    /// skips nothing.
    pub fn on_finished(
        &mut self,
        through: u64,
        done: &mut impl FnMut(&StepRecord),
    ) -> io::Result<()> {
        self.final_through = Some(self.final_through.map_or(through, |t| t.max(through)));
        self.drain(done)
    }

    /// Write every step that can be written, skipping gaps (shutdown), and flush.
    pub fn finish_all(&mut self, done: &mut impl FnMut(&StepRecord)) -> io::Result<()> {
        match self.states.keys().next_back().copied() {
            Some(last) => self.finish(last, done),
            None => self.flush(),
        }
    }

    /// Flush the output.
    pub fn flush(&mut self) -> io::Result<()> {
        match &mut self.out {
            Some(w) => w.flush(),
            None => Ok(()),
        }
    }

    /// Give the output back (tests).
    pub fn into_inner(self) -> Option<W> {
        self.out
    }

    /// Take the output out (to finish it): later lines are only paired, not written.
    pub fn take_output(&mut self) -> Option<W> {
        self.out.take()
    }

    /// Write consecutive complete steps from `next`.
    fn drain(&mut self, done: &mut impl FnMut(&StepRecord)) -> io::Result<()> {
        let Some(mut next) = self.next else {
            // No state yet: keep only the newest torques.
            while self.torques.len() > self.max_pending {
                self.torques.pop_first();
            }
            return Ok(());
        };
        while let Some(state) = self.states.get(&next).copied() {
            let torque = match self.torque_of(next) {
                Some(t) => t,
                None if self.torques.contains_key(&next) => break,
                None if self.refused.contains(&next) => {
                    if !self.states.contains_key(&(next + 1)) {
                        break;
                    }
                    self.notices.push(Notice::Gap {
                        from: next,
                        to: next,
                        missing: "a valid TorqueCommand (the plant refused it and applied its safe hold)",
                    });
                    self.states.remove(&next);
                    self.refused.remove(&next);
                    next += 1;
                    self.next = Some(next);
                    continue;
                }
                None => match self.held_for(next, state.q.len()) {
                    Some(t) => t,
                    None => break,
                },
            };
            self.states.remove(&next);
            self.torques.remove(&next);
            self.others.remove(&next);
            self.applied.remove(&next);
            self.refused.remove(&next);
            self.complete(StepRecord { state, torque }, done)?;
            next += 1;
            self.next = Some(next);
        }
        if self.pending() > self.max_pending {
            self.skip_gap(None, done)?;
        }
        Ok(())
    }

    /// In real-time mode, the torque the plant held over step `k` when torque `k` is not
    /// coming: a later torque, or the state two steps on, has already arrived. Before any
    /// torque, the zero torque of `dof` entries.
    fn held_for(&mut self, k: u64, dof: usize) -> Option<TorqueRec> {
        if !self.realtime {
            return None;
        }
        let later_torque = self.torques.range(k + 1..).next().is_some();
        let later_state = self.states.range(k + 2..).next().is_some();
        if !(later_torque || later_state) {
            return None;
        }
        let held = self.held.unwrap_or(TorqueRec {
            step: k,
            tau: Joints::zeros(dof),
            feedforward: None,
            feedback: None,
            q_ref: None,
            qd_ref: None,
            goal_id: 0,
        });
        self.notices.push(Notice::Held {
            step: k,
            from: held.step,
        });
        Some(held)
    }

    /// Step `next` cannot be completed: report the run of missing steps up to the next
    /// complete one and move past it. `through`: the last step of the run (finish; without a
    /// complete step after the gap, everything through it is missing); `None`: memory is full
    /// (without a complete step after the gap, only the oldest step is given up). Returns
    /// false when nothing was skipped.
    fn skip_gap(
        &mut self,
        through: Option<u64>,
        done: &mut impl FnMut(&StepRecord),
    ) -> io::Result<bool> {
        let Some(from) = self.next else {
            return Ok(false);
        };
        // The first step at or after `from` that has both halves.
        let resume = self
            .states
            .range(from..)
            .map(|(k, _)| *k)
            .find(|k| self.torques.contains_key(k) || self.applied.contains_key(k));
        let to = match (resume, through) {
            (Some(r), Some(end)) if r <= end => r.saturating_sub(1),
            (_, Some(end)) => end,
            (Some(r), None) => r.saturating_sub(1),
            (None, None) => from,
        };
        if to < from {
            return Ok(false);
        }
        let missing = match (
            self.states.range(from..=to).next().is_some(),
            self.torques.range(from..=to).next().is_some()
                || self.applied.range(from..=to).next().is_some(),
        ) {
            (false, true) => "JointState",
            (true, false) => "TorqueCommand",
            _ => "JointState/TorqueCommand",
        };
        self.notices.push(Notice::Gap { from, to, missing });
        self.states = self.states.split_off(&(to + 1));
        self.torques = self.torques.split_off(&(to + 1));
        self.others = self.others.split_off(&(to + 1));
        self.applied = self.applied.split_off(&(to + 1));
        self.refused = self.refused.split_off(&(to + 1));
        self.next = Some(to + 1);
        self.drain(done)?;
        Ok(true)
    }

    fn complete(&mut self, rec: StepRecord, done: &mut impl FnMut(&StepRecord)) -> io::Result<()> {
        if let Some(w) = &mut self.out {
            self.line_buf.clear();
            serde_json::to_writer(&mut self.line_buf, &rec.line()).map_err(io::Error::other)?;
            self.line_buf.push(b'\n');
            w.write_all(&self.line_buf)?;
        }
        if rec.torque.step == rec.state.step {
            self.held = Some(rec.torque);
        }
        self.written += 1;
        self.first.get_or_insert(rec.state.step);
        self.last = Some(rec);
        done(&rec);
        Ok(())
    }
}

/// Parse a recording back, bit-exactly (serde_json's `float_roundtrip` parser).
pub fn parse_lines(text: &str) -> Result<Vec<Line>, serde_json::Error> {
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(serde_json::from_str)
        .collect()
}

/// Why a record is not complete — every step from 0 (or from its first, with `late_ok`)
/// through the FINISHED step `through` (the last step written when the run did not finish),
/// with no gap — or `None` when it is.
pub fn completeness(
    first: Option<u64>,
    last: Option<u64>,
    through: Option<u64>,
    missing: u64,
    late_ok: bool,
) -> Option<String> {
    let Some(first) = first else {
        return Some("no step was recorded".to_string());
    };
    if first != 0 && !late_ok {
        return Some(format!(
            "it starts at step {first}, not 0 (the recorder missed the first steps; allow_late_start = true accepts that)"
        ));
    }
    if missing > 0 {
        return Some(format!(
            "{missing} step(s) are missing (see the recording_gap Events)"
        ));
    }
    match (through, last) {
        (Some(t), Some(l)) if l < t => {
            Some(format!("it ends at step {l}, the run finished at step {t}"))
        }
        _ => None,
    }
}
