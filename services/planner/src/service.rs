//! The planner on the bus: [`Planner`] is the message-driven state (goals by id, states waiting
//! for their goal, the results published so far), free of Zenoh so that it is unit-tested;
//! [`run`] wires it to the `goal`, `state`, `plan` topics and the `plan/history/<name>`
//! queryable.

use std::collections::{BTreeMap, BTreeSet};
use std::future::Future;

use wmra_bus::{EventSpec, Node};
use wmra_proto::topics::service;
use wmra_proto::{check, v1};

use crate::convert::trajectory_to_proto;
use crate::plan::{codes, plan, Start};
use crate::{effective_planner, Config};

/// What the planner wants done after a message.
#[derive(Debug, Clone)]
pub enum Output {
    /// Publish on `plan` (new, or re-published for a repeated state).
    Publish(v1::PlanResult),
    /// Publish an Event.
    Event(EventSpec<'static>),
}

/// A state that admitted a goal whose Goal message has not arrived yet.
#[derive(Debug, Clone, Copy)]
struct Waiting {
    step: u64,
    start: Start,
}

/// The planner's state: a pure function of the messages it has received.
#[derive(Debug)]
pub struct Planner {
    cfg: Config,
    source: String,
    /// Valid goals addressed to this planner, by id.
    goals: BTreeMap<u64, v1::Goal>,
    /// Goals addressed to this planner that failed `check::goal`, by id, with the reason (an
    /// admitted one is answered with an `invalid_goal` rejection).
    refused: BTreeMap<u64, String>,
    /// Ids of goals addressed to other planners.
    foreign: BTreeSet<u64>,
    /// Admitted goals whose Goal message is still to come.
    waiting: BTreeMap<u64, Waiting>,
    /// Every result published, by goal id.
    published: BTreeMap<u64, v1::PlanResult>,
    /// The same results in publication order (the history queryable's answer).
    history: Vec<v1::PlanResult>,
}

impl Planner {
    /// A planner with nothing received yet.
    pub fn new(cfg: Config) -> Self {
        let source = format!("{}/{}", service::PLANNER, cfg.instance);
        Self {
            cfg,
            source,
            goals: BTreeMap::new(),
            refused: BTreeMap::new(),
            foreign: BTreeSet::new(),
            waiting: BTreeMap::new(),
            published: BTreeMap::new(),
            history: Vec::new(),
        }
    }

    /// Every result published so far, in order.
    pub fn history(&self) -> &[v1::PlanResult] {
        &self.history
    }

    /// A received Goal.
    pub fn on_goal(&mut self, goal: v1::Goal) -> Vec<Output> {
        let id = goal.id;
        if effective_planner(&goal.planner) != self.cfg.instance {
            if id != 0 {
                self.foreign.insert(id);
                self.waiting.remove(&id);
            }
            return Vec::new();
        }
        if self.goals.contains_key(&id) || self.refused.contains_key(&id) {
            return vec![Output::Event(
                EventSpec::warn(
                    "duplicate_goal",
                    format!("Goal.id = {id} is already known to this planner: ignored"),
                )
                .goal(id),
            )];
        }
        let mut out = Vec::new();
        match check::goal(&goal) {
            Ok(_) => {
                self.goals.insert(id, goal);
            }
            Err(e) => {
                out.push(Output::Event(
                    EventSpec::warn(codes::INVALID_GOAL, format!("refused a goal: {e}")).goal(id),
                ));
                if id == 0 {
                    return out;
                }
                self.refused.insert(id, e.to_string());
            }
        }
        if let Some(w) = self.waiting.remove(&id) {
            out.extend(self.answer(id, w.step, &w.start));
        }
        out
    }

    /// True when the goal `id` has been received (accepted, refused, or addressed to another
    /// planner).
    pub fn knows(&self, id: u64) -> bool {
        self.goals.contains_key(&id) || self.refused.contains_key(&id) || self.foreign.contains(&id)
    }

    /// A received JointState.
    pub fn on_state(&mut self, state: &v1::JointState) -> Vec<Output> {
        let ours: Vec<u64> = state
            .admitted_goals
            .iter()
            .copied()
            .filter(|id| !self.foreign.contains(id))
            .collect();
        if ours.is_empty() {
            return Vec::new();
        }
        let start = match Start::from_state(state) {
            Ok(s) => s,
            Err(e) => {
                return vec![Output::Event(
                    EventSpec::warn(
                        "invalid_state",
                        format!(
                            "refused JointState {} admitting goals {ours:?}: {e}",
                            state.step
                        ),
                    )
                    .at(state.step, state.t),
                )]
            }
        };
        let mut out = Vec::new();
        for id in ours {
            if let Some(done) = self.published.get(&id) {
                if done.step == state.step {
                    // The plant re-sent the state: answer again with the same result.
                    out.push(Output::Publish(done.clone()));
                } else {
                    out.push(Output::Event(
                        EventSpec::warn(
                            "readmitted_goal",
                            format!(
                                "goal {id} was planned at step {}, JointState {} admits it \
                                 again: ignored",
                                done.step, state.step
                            ),
                        )
                        .goal(id)
                        .at(state.step, state.t),
                    ));
                }
            } else if self.goals.contains_key(&id) || self.refused.contains_key(&id) {
                out.extend(self.answer(id, state.step, &start));
            } else {
                self.waiting.insert(
                    id,
                    Waiting {
                        step: state.step,
                        start,
                    },
                );
            }
        }
        out
    }

    /// Plan goal `id` (known, valid or refused) admitted at `step`, record and publish it.
    fn answer(&mut self, id: u64, step: u64, start: &Start) -> Vec<Output> {
        let header = Some(wmra_proto::header(&self.source));
        let mut out = Vec::new();
        let outcome = if let Some(reason) = self.refused.get(&id) {
            let reason = reason.clone();
            out.push(Output::Event(
                EventSpec::error(codes::INVALID_GOAL, reason.clone())
                    .goal(id)
                    .at(step, start.t),
            ));
            v1::plan_result::Outcome::Rejected(v1::Rejection {
                code: codes::INVALID_GOAL.to_string(),
                reason,
            })
        } else if let Some(goal) = self.goals.get(&id) {
            match plan(&self.cfg.model, &self.cfg.params, goal, start) {
                Ok(p) => {
                    for w in p.warnings {
                        out.push(Output::Event(
                            EventSpec::warn(w.code, format!("goal {id}: {}", w.message))
                                .goal(id)
                                .at(step, start.t),
                        ));
                    }
                    v1::plan_result::Outcome::Trajectory(trajectory_to_proto(
                        &p.trajectory,
                        &p.target_q,
                    ))
                }
                Err(r) => {
                    out.push(Output::Event(
                        EventSpec::error(r.code, format!("goal {id} rejected: {}", r.reason))
                            .goal(id)
                            .at(step, start.t),
                    ));
                    v1::plan_result::Outcome::Rejected(r.to_proto())
                }
            }
        } else {
            return out;
        };
        let result = v1::PlanResult {
            header,
            goal_id: id,
            step,
            outcome: Some(outcome),
        };
        self.published.insert(id, result.clone());
        self.history.push(result.clone());
        // The result goes out before its Events.
        out.insert(0, Output::Publish(result));
        out
    }
}

/// Run the planner until `shutdown` resolves (then returns Ok).
pub async fn run(
    session: &zenoh::Session,
    cfg: Config,
    shutdown: impl Future<Output = ()> + Send,
) -> anyhow::Result<()> {
    // A config built in code (the embedded run, tests) is checked like one read from a file.
    cfg.params.validate()?;
    use anyhow::Context as _;
    let topics = cfg.topics.clone();
    let name = cfg.instance.clone();
    let builder = Node::join(session, topics.clone(), service::PLANNER, &name).await?;
    let goals = builder.subscriber::<v1::Goal>(topics.goal()).await?;
    let admitted = builder
        .subscriber::<v1::Goal>(topics.admitted_goal())
        .await?;
    let states = builder.subscriber::<v1::JointState>(topics.admit()).await?;
    let history_key = topics.plan_history(&name);
    let queryable = session
        .declare_queryable(history_key.clone())
        .await
        .map_err(|e| anyhow::anyhow!("declare queryable {history_key}: {e}"))?;
    let node = builder.announce().await?;
    let plans = node.publisher(topics.plan()).await?;
    tracing::info!(planner = %name, run = topics.run(), "planner ready");

    let mut planner = Planner::new(cfg);
    tokio::pin!(shutdown);
    loop {
        let outputs = tokio::select! {
            biased;
            () = &mut shutdown => break,
            r = goals.recv_raw() => match r.context("goal subscription")? {
                Ok(goal) => planner.on_goal(goal),
                Err(e) => vec![refused(goals.key(), &e)],
            },
            r = admitted.recv_raw() => match r.context("admitted-goal subscription")? {
                // The plant's copy: only news when the client's own publication never came.
                Ok(goal) if !planner.knows(goal.id) => planner.on_goal(goal),
                Ok(_) => Vec::new(),
                Err(e) => vec![refused(admitted.key(), &e)],
            },
            r = states.recv_raw() => match r.context("state subscription")? {
                Ok(state) => planner.on_state(&state),
                Err(e) => vec![refused(states.key(), &e)],
            },
            q = queryable.recv_async() => {
                let query = q.map_err(|e| anyhow::anyhow!("history queryable closed: {e}"))?;
                for r in planner.history() {
                    if let Err(e) = query.reply(history_key.clone(), wmra_proto::encode(r)).await {
                        tracing::warn!("history reply failed: {e}");
                    }
                }
                Vec::new()
            }
        };
        for o in outputs {
            match o {
                Output::Publish(r) => plans.put(&r).await?,
                Output::Event(ev) => node.event(ev).await,
            }
        }
    }
    tracing::info!(planner = %name, "planner stopped");
    Ok(())
}

/// The Event for a payload refused on `key` (as [`Node::recv`] would publish it).
pub(crate) fn refused(key: &str, e: &wmra_proto::DecodeError) -> Output {
    Output::Event(EventSpec::warn(
        e.code(),
        format!("refused a message on {key}: {e}"),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Params;
    use wmra_model::{Model, Vector4};
    use wmra_proto::check::to_vec3;
    use wmra_proto::topics::Topics;

    fn planner(name: &str) -> Planner {
        Planner::new(Config {
            topics: Topics::new("t").expect("run"),
            instance: name.to_string(),
            model: Model::default(),
            params: Params::default(),
        })
    }

    fn goal(id: u64, planner: &str) -> v1::Goal {
        let p = wmra_model::kinematics::tool_position(
            &Model::default(),
            &Vector4::new(1.3, 0.4, 1.0, 0.2),
        );
        v1::Goal {
            header: Some(wmra_proto::header("test")),
            id,
            target: Some(to_vec3([p.x, p.y, p.z])),
            planner: planner.to_string(),
            duration: Some(1.0),
            ..Default::default()
        }
    }

    fn state(step: u64, admitted: Vec<u64>) -> v1::JointState {
        v1::JointState {
            header: Some(wmra_proto::header("plant/main")),
            step,
            t: step as f64 * 1e-3,
            q: vec![1.0, 0.6, 1.2, 0.2],
            qd: vec![0.0; 4],
            tool: None,
            admitted_goals: admitted,
            applied_tau: Vec::new(),
        }
    }

    fn published(out: &[Output]) -> Vec<&v1::PlanResult> {
        out.iter()
            .filter_map(|o| match o {
                Output::Publish(r) => Some(r),
                Output::Event(_) => None,
            })
            .collect()
    }

    fn events(out: &[Output]) -> Vec<&EventSpec<'static>> {
        out.iter()
            .filter_map(|o| match o {
                Output::Event(e) => Some(e),
                Output::Publish(_) => None,
            })
            .collect()
    }

    #[test]
    fn goal_then_state_plans_once_and_repeats_on_resend() {
        let mut p = planner("default");
        assert!(p.on_goal(goal(5, "")).is_empty());
        let out = p.on_state(&state(10, vec![5]));
        let r = published(&out);
        assert_eq!(r.len(), 1);
        assert_eq!((r[0].goal_id, r[0].step), (5, 10));
        assert!(matches!(
            r[0].outcome,
            Some(v1::plan_result::Outcome::Trajectory(_))
        ));
        assert_eq!(
            r[0].header.as_ref().map(|h| h.source.as_str()),
            Some("planner/default")
        );
        let again = p.on_state(&state(10, vec![5]));
        assert_eq!(published(&again), r);
        assert_eq!(p.history().len(), 1);
        // States that admit nothing are ignored.
        assert!(p.on_state(&state(11, vec![])).is_empty());
    }

    #[test]
    fn state_before_goal_is_remembered() {
        let mut p = planner("default");
        assert!(p.on_state(&state(3, vec![8])).is_empty());
        let out = p.on_goal(goal(8, "default"));
        let r = published(&out);
        assert_eq!(r.len(), 1);
        assert_eq!(r[0].step, 3);
        if let Some(v1::plan_result::Outcome::Trajectory(t)) = &r[0].outcome {
            assert_eq!(t.segments[0].t0, 3e-3);
        } else {
            panic!("not a trajectory: {:?}", r[0]);
        }
    }

    #[test]
    fn goals_of_other_planners_are_ignored() {
        let mut p = planner("left");
        assert!(p.on_state(&state(1, vec![4])).is_empty());
        assert!(p.on_goal(goal(4, "")).is_empty());
        assert!(p.on_state(&state(2, vec![4])).is_empty());
        assert!(p.on_goal(goal(6, "left")).is_empty());
        assert_eq!(published(&p.on_state(&state(3, vec![4, 6]))).len(), 1);
    }

    #[test]
    fn duplicate_goal_is_an_event() {
        let mut p = planner("default");
        p.on_goal(goal(2, ""));
        let out = p.on_goal(goal(2, ""));
        let ev = events(&out);
        assert_eq!(ev.len(), 1);
        assert_eq!(ev[0].code, "duplicate_goal");
        assert_eq!(ev[0].goal_id, 2);
    }

    #[test]
    fn invalid_goal_is_an_event_and_rejected_if_admitted() {
        let mut p = planner("default");
        let mut g = goal(9, "");
        g.duration = Some(-1.0);
        let out = p.on_goal(g);
        let ev = events(&out);
        assert_eq!(ev[0].code, "invalid_goal");
        assert!(ev[0].message.contains("Goal.duration"), "{}", ev[0].message);
        assert!(published(&out).is_empty());
        let out = p.on_state(&state(4, vec![9]));
        let r = published(&out);
        match &r[0].outcome {
            Some(v1::plan_result::Outcome::Rejected(rej)) => {
                assert_eq!(rej.code, "invalid_goal");
                assert!(rej.reason.contains("Goal.duration"));
            }
            o => panic!("{o:?}"),
        }
        // id 0 is refused and not remembered.
        let out = p.on_goal(goal(0, ""));
        assert_eq!(events(&out)[0].code, "invalid_goal");
    }

    #[test]
    fn rejection_publishes_result_and_error_event() {
        let mut p = planner("default");
        let mut g = goal(3, "");
        g.target = Some(to_vec3([3.0, 0.0, 0.0]));
        p.on_goal(g);
        let out = p.on_state(&state(7, vec![3]));
        assert!(matches!(out[0], Output::Publish(_)));
        let r = published(&out);
        match &r[0].outcome {
            Some(v1::plan_result::Outcome::Rejected(rej)) => assert_eq!(rej.code, "out_of_reach"),
            o => panic!("{o:?}"),
        }
        let ev = events(&out);
        assert_eq!(ev[0].severity, v1::Severity::Error);
        assert_eq!(ev[0].code, "out_of_reach");
        assert_eq!((ev[0].goal_id, ev[0].step), (3, Some(7)));
    }

    #[test]
    fn invalid_state_admitting_a_goal_is_an_event() {
        let mut p = planner("default");
        p.on_goal(goal(1, ""));
        let mut s = state(2, vec![1]);
        s.qd = vec![0.0, f64::NAN, 0.0, 0.0];
        let out = p.on_state(&s);
        let ev = events(&out);
        assert_eq!(ev[0].code, "invalid_state");
        assert!(
            ev[0].message.contains("JointState.qd[1]"),
            "{}",
            ev[0].message
        );
        assert!(published(&out).is_empty());
    }
}
