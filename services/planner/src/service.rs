//! The planner on the bus: [`Planner`] is the message-driven state (the results published so
//! far, per run epoch), free of Zenoh so that it is unit-tested; [`run`] wires it to its
//! `admission/<name>` key, its own `plan/<name>` key and the `plan/history/<name>` queryable.
//!
//! Rules (docs and ARCHITECTURE.md): an Admission is answered once per (epoch, goal); a repeat
//! of it (the plant re-sent the state) gets the same PlanResult again; the PlanResult carries
//! the Admission's epoch, so a new run on the same run id starts a fresh history.

use std::collections::BTreeMap;
use std::future::Future;

use wmra_bus::{EventSpec, Node};
use wmra_proto::topics::service;
use wmra_proto::{v1, valid};
use wmra_wire::codec::trajectory_to_proto;

use crate::plan::{plan, Start};
use crate::Config;

/// Run generations whose results the history keeps (older ones are dropped).
pub const KEPT_EPOCHS: usize = 8;

/// What the planner wants done after a message.
#[derive(Debug, Clone)]
pub enum Output {
    /// Publish a new result on `plan/<name>` (and keep it in the history).
    Publish(v1::PlanResult),
    /// Publish a result again on `plan/<name>` (a repeated admission).
    Repeat(v1::PlanResult),
    /// Publish an Event.
    Event(EventSpec<'static>),
}

/// The results of one run generation.
#[derive(Debug, Clone, Default)]
struct Epoch {
    /// Every result published, by goal id.
    published: BTreeMap<u64, v1::PlanResult>,
    /// The same results in publication order (the history queryable's answer).
    history: Vec<v1::PlanResult>,
}

/// The planner's state: a pure function of the admissions it has received.
#[derive(Debug, Clone)]
pub struct Planner {
    cfg: Config,
    source: String,
    /// Results per epoch, in the order the epochs were first seen (at most [`KEPT_EPOCHS`]).
    epochs: Vec<(u64, Epoch)>,
}

impl Planner {
    /// A planner with nothing received yet.
    pub fn new(cfg: Config) -> Self {
        let source = format!("{}/{}", service::PLANNER, cfg.instance);
        Self {
            cfg,
            source,
            epochs: Vec::new(),
        }
    }

    /// Take back results published before (a restart with `history_dir`), in order.
    pub fn restore(&mut self, results: Vec<v1::PlanResult>) {
        for r in results {
            let e = self.epoch(wmra_proto::epoch_of(&r));
            if e.published.insert(r.goal_id, r.clone()).is_none() {
                e.history.push(r);
            }
        }
    }

    /// What this planner accepts (served on `planners/<name>`).
    pub fn info(&self) -> v1::PlannerInfo {
        let timing = match self.cfg.params.timing {
            crate::Timing::Velocity => format!(
                "timed at {} x the shortest duration within the velocity limits",
                self.cfg.params.duration_safety
            ),
            crate::Timing::Torque => format!(
                "timed to the shortest duration within the velocity limits and {} of the effort limits (inverse dynamics along the path)",
                self.cfg.params.effort_fraction
            ),
        };
        v1::PlannerInfo {
            header: Some(wmra_proto::header(&self.source)),
            name: self.cfg.instance.clone(),
            description: format!(
                "closed-form IK with the goal's track policy at every via point and the target (targets kept {} rad / {} m inside the limits when possible), cubic or quintic joint paths; {timing}",
                self.cfg.params.joint_margin, self.cfg.params.track_margin
            ),
            path_kinds: vec![v1::PathKind::Cubic as i32, v1::PathKind::Quintic as i32],
            track_policies: vec![
                v1::TrackPolicy::Nearest as i32,
                v1::TrackPolicy::Fixed as i32,
                v1::TrackPolicy::Manipulability as i32,
            ],
            via_points: true,
            fixed_duration: true,
        }
    }

    /// Every result published so far (all kept epochs, each in publication order).
    pub fn history(&self) -> impl Iterator<Item = &v1::PlanResult> {
        self.epochs.iter().flat_map(|(_, e)| e.history.iter())
    }

    fn epoch(&mut self, epoch: u64) -> &mut Epoch {
        let i = match self.epochs.iter().position(|(e, _)| *e == epoch) {
            Some(i) => i,
            None => {
                if self.epochs.len() >= KEPT_EPOCHS {
                    self.epochs.remove(0);
                }
                self.epochs.push((epoch, Epoch::default()));
                self.epochs.len() - 1
            }
        };
        &mut self.epochs[i].1
    }

    /// A received Admission.
    pub fn on_admission(&mut self, a: &v1::Admission) -> Vec<Output> {
        let dof = self.cfg.model.dof();
        let adm = match valid::admission(a, dof) {
            Ok(v) => v,
            Err(e) => {
                let id = a.goal.as_ref().map_or(0, |g| g.id);
                return vec![Output::Event(
                    EventSpec::refusal(
                        "invalid_admission",
                        format!("refused Admission {} (goal {id}): {e}", a.step),
                    )
                    .goal(id)
                    .at(a.step, a.t),
                )];
            }
        };
        // Runs on one run id follow each other with growing epochs: an Admission of an
        // earlier one is not the run's (it would only push the run's results out of the
        // history).
        let newest = self.epochs.iter().map(|(e, _)| *e).max();
        if let Some(newest) = newest.filter(|n| adm.epoch < *n) {
            let id = adm.view.id;
            return vec![Output::Event(
                EventSpec::refusal(
                    "stale_admission",
                    format!(
                        "Admission {} (goal {id}) of epoch {}, an earlier run's than epoch \
                         {newest}: ignored",
                        adm.step, adm.epoch
                    ),
                )
                .goal(id)
                .at(adm.step, adm.t),
            )];
        }
        if adm.view.planner != self.cfg.instance {
            // Not ours (only a wildcard put reaches this key with another planner's goal).
            return Vec::new();
        }
        let id = adm.view.id;
        let source = self.source.clone();
        let done = self.epoch(adm.epoch).published.get(&id).cloned();
        if let Some(done) = done {
            if done.step == adm.step {
                // The plant re-sent the state: answer again with the same result.
                return vec![Output::Repeat(done)];
            }
            return vec![Output::Event(
                EventSpec::warn(
                    "readmitted_goal",
                    format!(
                        "goal {id} was planned at step {}, an Admission at step {} admits it \
                         again: ignored",
                        done.step, adm.step
                    ),
                )
                .goal(id)
                .at(adm.step, adm.t),
            )];
        }
        let start = Start::from_admission(&adm);
        let mut out = Vec::new();
        let mut info = None;
        let outcome = match plan(&self.cfg.model, &self.cfg.params, &adm.goal, &start) {
            Ok(p) => {
                info = Some(v1::PlanInfo {
                    timing: p.timing.to_string(),
                    peak_effort_ratio: crate::timing::as_list(&p.peak_effort_ratio),
                });
                for w in p.warnings {
                    out.push(Output::Event(
                        EventSpec::warn(w.code, format!("goal {id}: {}", w.message))
                            .goal(id)
                            .at(adm.step, adm.t),
                    ));
                }
                v1::plan_result::Outcome::Trajectory(trajectory_to_proto(
                    &p.trajectory,
                    &p.target_q,
                    dof,
                ))
            }
            Err(r) => {
                out.push(Output::Event(
                    EventSpec::error(r.code, format!("goal {id} rejected: {}", r.reason))
                        .goal(id)
                        .at(adm.step, adm.t),
                ));
                v1::plan_result::Outcome::Rejected(r.to_proto())
            }
        };
        let result = v1::PlanResult {
            header: Some(wmra_proto::header_in(&source, adm.epoch)),
            goal_id: id,
            step: adm.step,
            outcome: Some(outcome),
            info,
        };
        let e = self.epoch(adm.epoch);
        e.published.insert(id, result.clone());
        e.history.push(result.clone());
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
    use anyhow::Context as _;
    use wmra_bus::ServiceParams as _;
    // A config built in code (the embedded run, tests) is checked like one read from a file.
    cfg.params.validate(&cfg.model)?;
    let topics = cfg.topics.clone();
    let name = cfg.instance.clone();
    let builder = Node::join(session, topics.clone(), service::PLANNER, &name).await?;
    let admissions = builder
        .subscriber::<v1::Admission>(topics.admission(&name))
        .await?;
    let history_key = topics.plan_history(&name);
    let queryable = session
        .declare_queryable(history_key.clone())
        .await
        .map_err(|e| anyhow::anyhow!("declare queryable {history_key}: {e}"))?;
    let info_key = topics.planner_info(&name);
    let info_queryable = session
        .declare_queryable(info_key.clone())
        .await
        .map_err(|e| anyhow::anyhow!("declare queryable {info_key}: {e}"))?;
    let mut planner = Planner::new(cfg.clone());
    let file = match &cfg.params.history_dir {
        Some(dir) => {
            let (file, old) = crate::history::HistoryFile::open(dir, topics.run(), &name)
                .with_context(|| format!("history_dir {}", dir.display()))?;
            tracing::info!(planner = %name, restored = old.len(), file = %file.path().display(), "plan history");
            planner.restore(old);
            Some(file)
        }
        None => None,
    };
    let info = wmra_proto::encode(&planner.info());
    // The token last: a peer that sees it sees the subscriber and the queryables too.
    let node = builder.announce().await?;
    let plans = node.publisher(topics.plan(&name)).await?;
    tracing::info!(planner = %name, run = topics.run(), "planner ready");

    tokio::pin!(shutdown);
    loop {
        // Biased: the history queries first (a dynamics service waits on them), then the
        // admissions.
        let outputs = tokio::select! {
            biased;
            () = &mut shutdown => break,
            q = queryable.recv_async() => {
                let query = q.map_err(|e| anyhow::anyhow!("history queryable closed: {e}"))?;
                for r in planner.history() {
                    if let Err(e) = query.reply(history_key.clone(), wmra_proto::encode(r)).await {
                        tracing::warn!("history reply failed: {e}");
                    }
                }
                Vec::new()
            }
            q = info_queryable.recv_async() => {
                let query = q.map_err(|e| anyhow::anyhow!("info queryable closed: {e}"))?;
                if let Err(e) = query.reply(info_key.clone(), info.clone()).await {
                    tracing::warn!("info reply failed: {e}");
                }
                Vec::new()
            }
            r = admissions.recv_raw() => match r.context("admission subscription")? {
                Ok(a) => {
                    // Its Events belong to the run of the admission.
                    node.set_epoch(wmra_proto::epoch_of(&a));
                    planner.on_admission(&a)
                }
                Err(e) => vec![Output::Event(wmra_bus::refused(admissions.key(), &e, e.code()))],
            },
        };
        for o in outputs {
            match o {
                Output::Publish(r) => {
                    if let Some(f) = &file {
                        f.append(&r)
                            .with_context(|| format!("plan history {}", f.path().display()))?;
                    }
                    plans.put(&r).await?
                }
                Output::Repeat(r) => plans.put(&r).await?,
                Output::Event(ev) => node.event(ev).await,
            }
        }
    }
    tracing::info!(planner = %name, "planner stopped");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Params;
    use wmra_model::chain::Chain;
    use wmra_model::Vector5;
    use wmra_proto::check::to_vec3;
    use wmra_proto::topics::Topics;

    fn planner(name: &str) -> Planner {
        Planner::new(Config {
            topics: Topics::new("t").expect("run"),
            instance: name.to_string(),
            model: Chain::default(),
            params: Params::default(),
        })
    }

    fn goal(id: u64, planner: &str) -> v1::Goal {
        let p = Chain::default().tool_position(&Vector5::new(1.3, 0.4, 1.0, 0.2, 0.0));
        v1::Goal {
            planner: planner.to_string(),
            duration: Some(1.0),
            ..wmra_testkit::goal("test", id, [p.x, p.y, p.z])
        }
    }

    fn admission(epoch: u64, step: u64, g: v1::Goal) -> v1::Admission {
        v1::Admission {
            header: Some(wmra_proto::header_in("plant/main", epoch)),
            step,
            t: step as f64 * 1e-3,
            q: vec![1.0, 0.6, 1.2, 0.2],
            qd: vec![0.0; 4],
            goal: Some(g),
        }
    }

    fn published(out: &[Output]) -> Vec<&v1::PlanResult> {
        out.iter()
            .filter_map(|o| match o {
                Output::Publish(r) | Output::Repeat(r) => Some(r),
                Output::Event(_) => None,
            })
            .collect()
    }

    fn events(out: &[Output]) -> Vec<&EventSpec<'static>> {
        out.iter()
            .filter_map(|o| match o {
                Output::Event(e) => Some(e),
                Output::Publish(_) | Output::Repeat(_) => None,
            })
            .collect()
    }

    #[test]
    fn an_admission_is_planned_once_and_repeated_on_resend() {
        let mut p = planner("default");
        let out = p.on_admission(&admission(7, 10, goal(5, "")));
        let r = published(&out);
        assert_eq!(r.len(), 1);
        assert_eq!((r[0].goal_id, r[0].step), (5, 10));
        assert!(matches!(
            r[0].outcome,
            Some(v1::plan_result::Outcome::Trajectory(_))
        ));
        let h = r[0].header.as_ref().expect("header");
        assert_eq!((h.source.as_str(), h.epoch), ("planner/default", 7));
        if let Some(v1::plan_result::Outcome::Trajectory(t)) = &r[0].outcome {
            assert_eq!(t.segments[0].t0, 10e-3);
        }
        let again = p.on_admission(&admission(7, 10, goal(5, "")));
        assert_eq!(published(&again), r);
        assert_eq!(p.history().count(), 1);
        // Admitted again at another step: an Event, no new plan.
        let out = p.on_admission(&admission(7, 11, goal(5, "")));
        assert_eq!(events(&out)[0].code, "readmitted_goal");
        assert_eq!(p.history().count(), 1);
    }

    #[test]
    fn a_new_epoch_is_a_new_run() {
        let mut p = planner("default");
        p.on_admission(&admission(1, 0, goal(1, "")));
        let out = p.on_admission(&admission(2, 0, goal(1, "")));
        let r = published(&out);
        assert_eq!(r.len(), 1, "goal 1 of run 2 is planned afresh");
        assert_eq!(r[0].header.as_ref().map(|h| h.epoch), Some(2));
        assert_eq!(p.history().count(), 2);
        for e in 3..(3 + KEPT_EPOCHS as u64) {
            p.on_admission(&admission(e, 0, goal(1, "")));
        }
        assert_eq!(p.history().count(), KEPT_EPOCHS);
    }

    #[test]
    fn admissions_for_other_planners_are_ignored() {
        let mut p = planner("left");
        assert!(p.on_admission(&admission(1, 1, goal(4, ""))).is_empty());
        assert_eq!(
            published(&p.on_admission(&admission(1, 3, goal(6, "left")))).len(),
            1
        );
    }

    #[test]
    fn invalid_admissions_are_events() {
        let mut p = planner("default");
        let mut g = goal(9, "");
        g.duration = Some(-1.0);
        let out = p.on_admission(&admission(1, 4, g));
        let ev = events(&out);
        assert_eq!(ev[0].code, "invalid_admission");
        assert!(
            ev[0].message.contains("Admission.goal.duration"),
            "{}",
            ev[0].message
        );
        assert!(published(&out).is_empty());
        let mut a = admission(1, 2, goal(1, ""));
        a.qd = vec![0.0, f64::NAN, 0.0, 0.0];
        let out = p.on_admission(&a);
        assert!(
            events(&out)[0].message.contains("Admission.qd[1]"),
            "{}",
            events(&out)[0].message
        );
    }

    #[test]
    fn rejection_publishes_result_and_error_event() {
        let mut p = planner("default");
        let mut g = goal(3, "");
        g.target = Some(to_vec3([3.0, 0.0, 0.0]));
        let out = p.on_admission(&admission(1, 7, g));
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
}
