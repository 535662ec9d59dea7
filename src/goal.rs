//! `wmra goal`: send a goal to a running system, optionally waiting for the run to finish.

use std::time::Duration;

use anyhow::{bail, Context};
use wmra_bus::{Node, ZenohArgs};
use wmra_proto::topics::service;
use wmra_proto::v1;

/// Send `goal` on the bus of `zenoh` and, with `wait`, wait for the plant's FINISHED status.
/// Returns the FINISHED status (or None without `wait`).
pub async fn send(
    zenoh: &ZenohArgs,
    goal: v1::Goal,
    wait: Option<Duration>,
) -> anyhow::Result<Option<v1::ClockStatus>> {
    wmra_proto::check::goal(&goal).map_err(|e| anyhow::anyhow!("{e}"))?;
    let topics = zenoh.topics()?;
    let session = zenoh.open().await?;
    let b = Node::join(
        &session,
        topics.clone(),
        service::CLI,
        &format!("goal-{}", goal.id),
    )
    .await?;
    let clock = b.subscriber::<v1::ClockStatus>(topics.clock()).await?;
    let plans = b.subscriber::<v1::PlanResult>(topics.plan()).await?;
    let node = b.announce().await?;
    let publ = node.publisher(topics.goal()).await?;
    // The plant admits goals: make sure one is there to hear this one.
    let mut plant = wmra_bus::Liveness::watch(&session, topics.alive_any(service::PLANT)).await?;
    if !plant.wait_any(Duration::from_secs(30)).await? {
        bail!(
            "no plant is alive on run {:?} (liveliness {})",
            topics.run(),
            topics.alive_any(service::PLANT)
        );
    }
    let mut goal = goal;
    goal.header = Some(node.header());
    let id = goal.id;
    publ.put(&goal).await?;
    let Some(wait) = wait else {
        let _ = session.close().await;
        return Ok(None);
    };
    let result = tokio::time::timeout(wait, async {
        loop {
            tokio::select! {
                c = node.recv(&clock) => {
                    let c = c?;
                    if c.phase == v1::ClockPhase::Finished as i32 {
                        return anyhow::Ok(c);
                    }
                }
                p = node.recv(&plans) => {
                    let p = p?;
                    if p.goal_id == id {
                        if let Some(v1::plan_result::Outcome::Rejected(r)) = &p.outcome {
                            eprintln!("goal {id} rejected by the planner: {} ({})", r.reason, r.code);
                        }
                    }
                }
            }
        }
    })
    .await
    .with_context(|| format!("no FINISHED clock status within {} s", wait.as_secs_f64()))??;
    let _ = session.close().await;
    Ok(Some(result))
}
