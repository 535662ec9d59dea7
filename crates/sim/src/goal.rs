//! `wmra goal`: send a goal to a running system and hear what became of it.
//!
//! The plant answers every goal with an Event on `event`: `goal_admitted` (with its step) or
//! `goal_refused` (with the reason: a field out of bounds, a planner that is not alive). An
//! admitted goal that then ends rejected — by its planner, or because its PlanResult broke the
//! contract or never came — gets `goal_rejected`. With `--wait` the command also waits for the
//! plant's `ClockStatus FINISHED`. Every wait is bounded and names what it waited for.

use std::time::Duration;

use anyhow::{bail, Context};
use wmra_bus::{Liveness, Node, ZenohArgs};
use wmra_proto::topics::service;
use wmra_proto::v1;

/// How long the plant has to say whether it admitted the goal (its `planner_timeout` is
/// 1 s by default).
pub const ADMISSION_WAIT: Duration = Duration::from_secs(10);
/// How long to wait for a plant to be reachable.
pub const PLANT_WAIT: Duration = Duration::from_secs(30);
/// The pause before sending to a plant whose token appeared only while we waited (its session's
/// declarations of our subscriptions are still in flight).
pub const FRESH_PLANT_SETTLE: Duration = Duration::from_millis(300);

/// What became of a goal.
#[derive(Debug, Clone, PartialEq)]
pub enum GoalOutcome {
    /// Admitted at this step (without `wait`).
    Admitted {
        /// The admitting step.
        step: u64,
    },
    /// The run finished (with `wait`): the plant's FINISHED status.
    Finished(v1::ClockStatus),
}

/// Send `goal` on the bus of `zenoh`; the error names the plant's reason when it refuses or
/// rejects the goal. With `wait`, wait for the plant's FINISHED status.
pub async fn send(
    zenoh: &ZenohArgs,
    goal: v1::Goal,
    wait: Option<Duration>,
) -> anyhow::Result<GoalOutcome> {
    wmra_proto::valid::goal(&goal).map_err(|e| anyhow::anyhow!("{e}"))?;
    let topics = zenoh.topics()?;
    let session = zenoh.open().await?;
    let result = send_on(&session, &topics, goal, wait).await;
    let _ = session.close().await;
    result
}

/// As [`send`], on an open `session` of the run `topics`.
pub async fn send_on(
    session: &zenoh::Session,
    topics: &wmra_proto::topics::Topics,
    goal: v1::Goal,
    wait: Option<Duration>,
) -> anyhow::Result<GoalOutcome> {
    let id = goal.id;
    let b = Node::join(session, topics.clone(), service::CLI, &format!("goal-{id}")).await?;
    let clock = b.subscriber::<v1::ClockStatus>(topics.clock()).await?;
    let events = b.subscriber::<v1::Event>(topics.event()).await?;
    let node = b.announce().await?;
    let publ = node.publisher(topics.goal()).await?;
    // The plant admits goals: make sure one is there to hear this one.
    let mut plant = Liveness::watch(session, topics.alive_any(service::PLANT)).await?;
    plant.poll();
    let was_alive = plant.any();
    if !plant.wait_any(PLANT_WAIT).await? {
        bail!(
            "no plant is alive on run {:?}: no liveliness token {} within {} s",
            topics.run(),
            topics.alive_any(service::PLANT),
            PLANT_WAIT.as_secs()
        );
    }
    if !was_alive {
        // The plant has only just come up: give its session a moment to learn (from the router
        // or its peers) that we subscribe to its Events, or its goal_admitted may go nowhere.
        tokio::time::sleep(FRESH_PLANT_SETTLE).await;
    }
    let mut goal = goal;
    goal.header = Some(node.header());
    publ.put(&goal).await?;

    // First the plant's word on the goal (an Event in another's name decides nothing); it
    // names the run's epoch, whose FINISHED ends the wait.
    let from_plant = |ev: &v1::Event| {
        ev.header
            .as_ref()
            .is_some_and(|h| wmra_proto::sent_by(&h.source, service::PLANT))
    };
    let (step, epoch) = tokio::time::timeout(ADMISSION_WAIT, async {
        loop {
            let ev = node.recv(&events).await?;
            if ev.goal_id != id || !from_plant(&ev) {
                continue;
            }
            match ev.code.as_str() {
                "goal_admitted" | "goal_late" => {
                    return anyhow::Ok((ev.step.unwrap_or(0), wmra_proto::epoch_of(&ev)))
                }
                "goal_refused" => bail!("goal {id} refused by the plant: {}", ev.message),
                _ => {}
            }
        }
    })
    .await
    .with_context(|| {
        format!(
            "no goal_admitted / goal_refused Event for goal {id} on {} within {} s",
            topics.event(),
            ADMISSION_WAIT.as_secs()
        )
    })??;
    let Some(wait) = wait else {
        return Ok(GoalOutcome::Admitted { step });
    };
    let status = tokio::time::timeout(wait, async {
        loop {
            tokio::select! {
                c = node.recv(&clock) => {
                    let c = c?;
                    if c.phase == v1::ClockPhase::Finished as i32 && wmra_proto::epoch_of(&c) == epoch {
                        return anyhow::Ok(c);
                    }
                }
                ev = node.recv(&events) => {
                    let ev = ev?;
                    if ev.goal_id == id && wmra_proto::epoch_of(&ev) == epoch {
                        match ev.code.as_str() {
                            "goal_rejected" => bail!("{}", ev.message),
                            "plan_refused" | "plan_timeout" => eprintln!("{}: {}", ev.code, ev.message),
                            _ => {}
                        }
                    }
                }
            }
        }
    })
    .await
    .with_context(|| {
        format!(
            "goal {id} admitted at step {step}, but no FINISHED ClockStatus of epoch {epoch} on {} within --wait {} s",
            topics.clock(),
            wait.as_secs_f64()
        )
    })??;
    Ok(GoalOutcome::Finished(status))
}
