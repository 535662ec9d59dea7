//! The dynamics service on the bus: [`run`] wires the [`Controller`] to `state`, `plan/*` and
//! `torque`, times the awaited plans (`plan_timeout`), and loads `plan/history/*` at the first
//! state of each run epoch.

use std::collections::HashMap;
use std::future::Future;
use std::time::Duration;

use anyhow::Context as _;
use wmra_bus::Node;
use wmra_proto::topics::{service, Topics};
use wmra_proto::{v1, valid};

use crate::controller::{Controller, Output};
use crate::Config;

/// Run the dynamics service until `shutdown` resolves (then returns Ok).
pub async fn run(
    session: &zenoh::Session,
    cfg: Config,
    shutdown: impl Future<Output = ()> + Send,
) -> anyhow::Result<()> {
    use wmra_bus::ServiceParams as _;
    // A config built in code (the embedded run, tests) is checked like one read from a file.
    cfg.params.validate(&cfg.model)?;
    let topics = cfg.topics.clone();
    let instance = cfg.instance.clone();
    let plan_timeout = Duration::from_secs_f64(cfg.params.plan_timeout);
    let history_timeout = Duration::from_secs_f64(cfg.params.history_timeout);
    let builder = Node::join(session, topics.clone(), service::DYNAMICS, &instance).await?;
    let states = builder.subscriber::<v1::JointState>(topics.state()).await?;
    let plans = builder
        .subscriber::<v1::PlanResult>(topics.plan_all())
        .await?;
    let node = builder.announce().await?;
    let torque = Torques {
        control: node.publisher(topics.torque()).await?,
        record: node.record_publisher(topics.record_torque()).await?,
    };
    let mut ctl = Controller::new(cfg);
    tracing::info!(dynamics = %instance, run = topics.run(), "dynamics ready");

    tokio::pin!(shutdown);
    // When each awaited goal started waiting (wall clock: plan_timeout bounds a peer).
    let mut since: HashMap<u64, tokio::time::Instant> = HashMap::new();
    // While a plan is awaited, the planners' history is read again at this interval (a plan
    // admitted before a restart, a planner that restarted too).
    let retry = Duration::from_millis(500);
    let mut retry_at: Option<tokio::time::Instant> = None;
    // Consecutive turns served by the state branch.
    let mut streak = 0u32;
    loop {
        let overdue_at = since.values().min().map(|t| *t + plan_timeout);
        // After STATE_BUDGET states in a row a plan already queued goes first: a flood of
        // states (another run's, invalid ones) cannot hold a plan back.
        let queued_plan = if streak >= STATE_BUDGET {
            streak = 0;
            plans.try_recv_raw()
        } else {
            None
        };
        // Biased: the control path first — states, then plans (a state waiting for its plan
        // is released when the plan comes) — then the timers.
        let mut from_states = false;
        let outputs = if let Some(r) = queued_plan {
            match r {
                Ok(r) => ctl.on_plan(&r),
                Err(e) => refused_plan(&plans, &e),
            }
        } else {
            tokio::select! {
                biased;
                () = &mut shutdown => break,
                r = states.recv_raw() => match r.context("state subscription")? {
                    Ok(s) => {
                        let mut out = Vec::new();
                        let epoch = wmra_proto::epoch_of(&s);
                        if ctl.epoch().is_none_or(|e| epoch > e)
                            && valid::joint_state(&s, ctl.dof()).is_ok()
                        {
                            // A new run (or this service's first state): start afresh from the
                            // planners' history of that run.
                            out.extend(ctl.begin_epoch(epoch));
                            node.set_epoch(epoch);
                            since.clear();
                            out.extend(load_history(session, &topics, epoch, history_timeout, &mut ctl, true).await?);
                        }
                        out.extend(ctl.on_state(&s));
                        from_states = true;
                        out
                    }
                    Err(e) => {
                        from_states = true;
                        let also = states.take_folded_like(&e);
                        vec![Output::Event(wmra_bus::refused(states.key(), &e, e.code()).also(also))]
                    }
                },
                r = plans.recv_raw() => {
                    match r.context("plan subscription")? {
                        Ok(r) => ctl.on_plan(&r),
                        Err(e) => refused_plan(&plans, &e),
                    }
                }
                () = sleep_until(retry_at), if retry_at.is_some() => {
                    retry_at = None;
                    match ctl.epoch() {
                        Some(epoch) => load_history(session, &topics, epoch, history_timeout, &mut ctl, false).await?,
                        None => Vec::new(),
                    }
                }
                () = sleep_until(overdue_at), if overdue_at.is_some() => {
                    let now = tokio::time::Instant::now();
                    let due: Vec<(u64, f64)> = since
                        .iter()
                        .filter(|(_, t)| now >= **t + plan_timeout)
                        .map(|(g, t)| (*g, (now - *t).as_secs_f64()))
                        .collect();
                    let mut out = Vec::new();
                    for (g, waited) in due {
                        since.remove(&g);
                        out.extend(ctl.expire(g, waited));
                    }
                    out
                }
            }
        };
        streak = if from_states { streak + 1 } else { 0 };
        for o in outputs {
            emit(&node, &torque, &ctl, o).await?;
        }
        since.retain(|g, _| ctl.awaited().contains_key(g));
        if ctl.awaited().is_empty() {
            retry_at = None;
        } else if retry_at.is_none() {
            retry_at = Some(tokio::time::Instant::now() + retry);
        }
        for g in ctl.awaited().keys() {
            since.entry(*g).or_insert_with(tokio::time::Instant::now);
        }
    }
    tracing::info!(dynamics = %instance, "dynamics stopped");
    Ok(())
}

/// States served in a row before a queued plan goes first.
const STATE_BUDGET: u32 = 64;

/// A plan payload that failed to decode (malformed, no header, another schema, a wildcard key,
/// a sender that is not a planner): not addressed to this run, so a refusal Event
/// (rate-limited, standing for those its subscription counted behind it) and nothing else — it
/// never ends a goal.
fn refused_plan(plans: &wmra_bus::Sub<v1::PlanResult>, e: &wmra_proto::DecodeError) -> Vec<Output> {
    let also = plans.take_folded_like(e);
    vec![Output::Event(
        wmra_bus::refused(plans.key(), e, e.code()).also(also),
    )]
}

async fn sleep_until(at: Option<tokio::time::Instant>) {
    match at {
        Some(t) => tokio::time::sleep_until(t).await,
        None => std::future::pending().await,
    }
}

/// Each command goes to the plant on `torque` (never dropped) and to the recorder on
/// `record/torque` (droppable: a recorder cut off never holds up the lockstep).
struct Torques {
    control: wmra_bus::Pub,
    record: wmra_bus::Pub,
}

async fn emit(node: &Node, torque: &Torques, ctl: &Controller, o: Output) -> anyhow::Result<()> {
    match o {
        Output::Publish(cmd) => {
            let bytes = wmra_proto::encode(&ctl.message(&cmd));
            torque.control.put_bytes(bytes.clone()).await?;
            torque.record.put_bytes(bytes).await?;
        }
        Output::Event(ev) => node.event(ev).await,
    }
    Ok(())
}

/// Feed the controller every PlanResult of `epoch` that the planners' history queryables hold
/// (`first`: the epoch's first load, logged at info; a re-read while a plan is awaited, every
/// 0.5 s, at debug).
async fn load_history(
    session: &zenoh::Session,
    topics: &Topics,
    epoch: u64,
    timeout: Duration,
    ctl: &mut Controller,
    first: bool,
) -> anyhow::Result<Vec<Output>> {
    let answers =
        wmra_bus::query_all::<v1::PlanResult>(session, &topics.plan_history_all(), timeout).await?;
    let mut out: Vec<Output> = answers.refused.into_iter().map(Output::Event).collect();
    let mut count = 0usize;
    for r in answers.ok {
        if wmra_proto::epoch_of(&r) == epoch {
            count += 1;
            out.extend(ctl.on_plan(&r));
        }
    }
    if first {
        tracing::info!(epoch, reloaded = count, "plan history of the run loaded");
    } else {
        tracing::debug!(
            epoch,
            reloaded = count,
            "plan history read again for an awaited plan"
        );
    }
    Ok(out)
}
