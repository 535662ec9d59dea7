//! The plant's side of the bus: its subscriptions and publishers ([`Io`]) and what it does with
//! a goal (refuse, admit, or let it wait for its planner), a rejection from the torque stream,
//! and the clock status.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Duration;

use zenoh::handlers::FifoChannelHandler;
use zenoh::query::{Query, Queryable};

use tokio::time::Instant;
use wmra_bus::{EventSpec, Liveness, Node, Pub, Sub};
use wmra_proto::topics::service;
use wmra_proto::v1;

use crate::clock::Clock;
use crate::faults::{Fault, Kind, PlantFaults};
use crate::goals::WaitingGoals;
use crate::history::History;

/// The plant's subscriptions and publishers.
pub(crate) struct Io {
    pub(crate) node: Node,
    pub(crate) torque: Sub<v1::TorqueCommand>,
    pub(crate) goal: Sub<v1::Goal>,
    pub(crate) control: Sub<v1::ClockControl>,
    pub(crate) state_pub: Pub,
    /// One publisher per planner addressed so far (`admission/<planner>`).
    pub(crate) admission_pubs: HashMap<String, Pub>,
    pub(crate) clock_pub: Pub,
    pub(crate) dynamics: Liveness,
    pub(crate) planners: Liveness,
    /// Goals waiting for their planner's token.
    pub(crate) waiting: WaitingGoals,
    /// The recent steps, served on `state/history`.
    pub(crate) history: History,
    pub(crate) queryable: Queryable<FifoChannelHandler<Query>>,
    /// The checkpoint file, when checkpointing.
    pub(crate) checkpoint: Option<PathBuf>,
    /// The `wait_for` services, watched (the end of the run waits for a missing one).
    pub(crate) waited_for: Vec<(String, Liveness)>,
    /// Faults this plant injects.
    pub(crate) faults: PlantFaults,
}

impl Io {
    pub(crate) fn header(&self) -> v1::Header {
        self.node.header()
    }

    pub(crate) async fn publish_state(&mut self, clock: &mut Clock) -> anyhow::Result<()> {
        let header = self.header();
        // The admissions first: a planner plans from them while the dynamics service waits.
        for (planner, a) in clock.admission_messages(&header) {
            if !self.admission_pubs.contains_key(&planner) {
                let key = self.node.topics().admission(&planner);
                let p = self.node.publisher(key).await?;
                self.admission_pubs.insert(planner.clone(), p);
            }
            if let Some(p) = self.admission_pubs.get(&planner) {
                p.put(&a).await?;
            }
        }
        let msg = clock.state_message(header);
        self.history.on_state(&msg);
        let k = msg.step;
        if let Some(f) = self.faults.take(k, |f| matches!(f, Kind::DelayState(_))) {
            if let Kind::DelayState(ms) = f.kind {
                self.fault_event(&f, clock).await;
                tokio::time::sleep(Duration::from_millis(ms)).await;
            }
        }
        if let Some(f) = self.faults.take(k, |f| matches!(f, Kind::DropState)) {
            self.fault_event(&f, clock).await;
            return Ok(());
        }
        self.state_pub.put(&msg).await?;
        Ok(())
    }

    /// Say that a fault was injected (an Event in the record).
    pub(crate) async fn fault_event(&self, f: &Fault, clock: &Clock) {
        self.node
            .event(EventSpec::warn("fault_injected", f.describe()).at(f.step, clock.t()))
            .await;
    }

    /// Write the checkpoint of `clock` (when checkpointing). A failure is an error Event: the
    /// run goes on, but could not be resumed from here.
    pub(crate) async fn save_checkpoint(&self, clock: &Clock) {
        let Some(path) = &self.checkpoint else {
            return;
        };
        if let Err(e) = clock.checkpoint(self.node.topics().run()).write(path) {
            self.node
                .event(
                    EventSpec::error(
                        "checkpoint_failed",
                        format!(
                            "{e}: the run goes on, but cannot be resumed from step {}",
                            clock.step()
                        ),
                    )
                    .at(clock.step(), clock.t()),
                )
                .await;
        }
    }

    /// Answer a `state/history` query: the steps from `from=<step>` on, in chunks.
    pub(crate) async fn answer_history(&self, q: Query) {
        let key = self.node.topics().state_history();
        match crate::history::from_parameter(q.parameters().as_str()) {
            Ok(from) => {
                for r in self.history.replies(&self.header(), from) {
                    if let Err(e) = q.reply(key.clone(), wmra_proto::encode(&r)).await {
                        tracing::warn!("{key}: reply failed: {e}");
                    }
                }
            }
            Err(why) => {
                if let Err(e) = q.reply_err(why).await {
                    tracing::warn!("{key}: error reply failed: {e}");
                }
            }
        }
    }

    pub(crate) async fn publish_clock(
        &mut self,
        clock: &Clock,
        phase: v1::ClockPhase,
        reason: &str,
        success: bool,
    ) -> anyhow::Result<()> {
        let msg = v1::ClockStatus {
            header: Some(self.header()),
            mode: clock.mode() as i32,
            phase: phase as i32,
            step: clock.step(),
            t: clock.t(),
            reason: reason.to_string(),
            missed_deadlines: clock.missed_deadlines(),
            success,
            final_tau: if phase == v1::ClockPhase::Finished {
                self.history.torque_of(clock.step()).unwrap_or_default()
            } else {
                Vec::new()
            },
        };
        if phase == v1::ClockPhase::Finished {
            self.history.on_finished(msg.clone());
        }
        self.clock_pub.put(&msg).await?;
        Ok(())
    }

    /// A goal from a client: refused at once when its fields are invalid, admitted when its
    /// planner is alive, else it waits (at most `planner_timeout`) for that planner's token.
    pub(crate) async fn on_goal(&mut self, clock: &mut Clock, goal: v1::Goal) {
        match clock.check_goal(&goal) {
            Err(reason) => self.refuse_goal(goal.id, reason).await,
            Ok(planner) => {
                if self.waiting.contains(goal.id) {
                    self.refuse_goal(
                        goal.id,
                        format!(
                            "goal refused: Goal.id = {} is already waiting for planner {planner:?}",
                            goal.id
                        ),
                    )
                    .await;
                    return;
                }
                let key = self.node.topics().alive(service::PLANNER, &planner);
                self.planners.poll();
                if self.planners.alive().contains(&key) {
                    self.admit(clock, &goal).await;
                } else {
                    let wait = Duration::from_secs_f64(clock.params().planner_timeout);
                    self.waiting.push(goal, planner, key, Instant::now() + wait);
                }
            }
        }
    }

    pub(crate) async fn admit(&mut self, clock: &mut Clock, goal: &v1::Goal) {
        match clock.admit(goal) {
            Ok(adm) => {
                // On disk before anyone hears of it: a plant resumed later still has the goal.
                self.save_checkpoint(clock).await;
                let mut ev = EventSpec::info(
                    "goal_admitted",
                    format!(
                        "goal {} admitted at step {} (t = {:.6} s)",
                        goal.id, adm.step, adm.t
                    ),
                )
                .goal(goal.id)
                .at(adm.step, adm.t);
                if let Some(late) = adm.late_by {
                    ev = EventSpec::warn(
                        "goal_late",
                        format!(
                            "goal {} asked for start_time {:.6} s but arrived late: admitted at step {} (t = {:.6} s), {:.6} s later",
                            goal.id,
                            adm.t - late,
                            adm.step,
                            adm.t,
                            late
                        ),
                    )
                    .goal(goal.id)
                    .at(adm.step, adm.t);
                }
                self.node.event(ev).await;
            }
            Err(reason) => self.refuse_goal(goal.id, reason).await,
        }
    }

    /// A goal refused: an Event, rate-limited per code (a storm of bad goals costs a counter
    /// each, not a log line and a message each).
    pub(crate) async fn refuse_goal(&self, id: u64, reason: String) {
        self.node
            .event(EventSpec::error("goal_refused", reason).goal(id).folded())
            .await;
    }

    /// One payload from `goal`: a goal to handle, or a refusal (decode error, wrong schema).
    pub(crate) async fn on_goal_payload(
        &mut self,
        clock: &mut Clock,
        r: Result<v1::Goal, wmra_proto::DecodeError>,
    ) {
        match r {
            Ok(g) => self.on_goal(clock, g).await,
            Err(e) => {
                self.node
                    .event(wmra_bus::refused(self.goal.key(), &e, e.code()))
                    .await
            }
        }
    }

    /// Admit the waiting goals whose planner is alive now; refuse those past their deadline.
    pub(crate) async fn settle_waiting(&mut self, clock: &mut Clock) {
        self.planners.poll();
        let alive = self.planners.alive().clone();
        let (ready, expired) = self.waiting.settle(&alive, Instant::now());
        for goal in ready {
            self.admit(clock, &goal).await;
        }
        for (goal, planner) in expired {
            let names: Vec<String> = alive
                .iter()
                .filter_map(|k| k.rsplit('/').next().map(str::to_string))
                .collect();
            self.refuse_goal(
                goal.id,
                format!(
                    "goal {} refused: Goal.planner = {planner:?} names no live planner: no liveliness token {} within planner_timeout = {} s (planners alive: {names:?})",
                    goal.id,
                    self.node.topics().alive(service::PLANNER, &planner),
                    clock.params().planner_timeout
                ),
            )
            .await;
        }
    }

    /// Report a rejection the torque stream carries (once per goal).
    pub(crate) async fn report_rejection(&self, clock: &mut Clock) {
        if let Some((id, reason)) = clock.new_rejection() {
            self.node
                .event(
                    EventSpec::error("goal_rejected", format!("goal {id} was rejected: {reason}"))
                        .goal(id)
                        .at(clock.step(), clock.t()),
                )
                .await;
        }
    }
}
