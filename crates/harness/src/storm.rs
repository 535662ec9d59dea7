//! A storm client: while a run goes on, publish random bytes and wrong-but-valid messages on a
//! run's keys at a set rate — the load under which refusals never stall the run. Every
//! message it sends is one the run must refuse or ignore: random bytes, a wrong schema, NaN
//! targets and states, goals with id 0 or a duration out of bounds or naming no live planner,
//! bogus plans, states and admissions of a stale epoch, torques for stale or future steps or
//! absurd ones of another run's epoch, replays of the run's own torque commands, unknown
//! control commands, stale clock statuses; each message in the name of the service that
//! produces it (`plant/storm`, `dynamics/storm`, `planner/storm`), now and then in another's.
//! It never impersonates a producer with the run's own epoch at the run's current step
//! (nothing on the bus can tell such a message from the real one).
//!
//! [`Kinds`] picks the keys: everything ([`Kinds::All`], the full storm), goals only
//! ([`Kinds::Goals`]: 1000 goals/s in the soak), torques only ([`Kinds::Torques`]), Events only
//! ([`Kinds::Events`]; [`Kinds::PlannerEvents`] all on one role's key), or plans for the run's own goal that miss one address
//! ([`Kinds::Plans`]).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use wmra_proto::check::to_vec3;
use wmra_proto::topics::Topics;
use wmra_proto::v1;
use zenoh::qos::CongestionControl;

/// Which keys a storm hits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Kinds {
    /// Every key of the run.
    All,
    /// `goal` only.
    Goals,
    /// `torque` only: wrong steps, duplicates (replays), other epochs, absurd values.
    Torques,
    /// `event` only: random bytes, wrong schemas and Events of every severity in the name of
    /// every service (every service and client reads Events).
    Events,
    /// `event/planner` only: the [`Kinds::Events`] storm, every Event on the planner role's
    /// own key: what one compromised planner certificate can put past the secured router's
    /// access control.
    PlannerEvents,
    /// `plan/*` only: PlanResults for goal 1 at step 0 (the goal a routed client sends) that
    /// miss one address: a wrong schema, an earlier epoch, another step, another planner, a
    /// sender that is no planner; half valid plans to another posture, half broken.
    Plans,
}

/// The goal a [`Kinds::Plans`] storm aims at: id 1, admitted at step 0 (what
/// `routed::Client::send_goal` sends).
pub const PLAN_GOAL: (u64, u64) = (1, 0);

/// What a storm sent.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct StormCounts {
    /// Messages published.
    pub sent: u64,
    /// Of them on `goal`.
    pub goals: u64,
    /// Of them on `torque`.
    pub torques: u64,
    /// Of them [`Kinds::Plans`]' PlanResults.
    pub plans: u64,
    /// Wall seconds it ran.
    pub seconds: f64,
    /// Messages published per key.
    pub keys: std::collections::BTreeMap<String, u64>,
}

/// Stops a running storm.
#[derive(Debug, Clone, Default)]
pub struct StormStop(Arc<AtomicBool>);

impl StormStop {
    /// Stop it.
    pub fn stop(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
    fn stopped(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

use wmra_proto::topics::service::{BRIDGE, CLI, DYNAMICS as DYN, PLANNER, PLANT};

/// The roles whose Event keys (`event/<role>`) a storm puts on.
const EVENT_ROLES: [&str; 5] = [PLANT, PLANNER, DYN, BRIDGE, CLI];

/// Which of [`EVENT_ROLES`]' keys an Event's bytes go on: its header's role, one time in ten
/// (and for bytes naming no role) another.
fn event_key(rng: &mut StdRng, bytes: &[u8]) -> usize {
    let role = <v1::Event as prost::Message>::decode(bytes)
        .ok()
        .and_then(|e| e.header)
        .and_then(|h| {
            EVENT_ROLES
                .iter()
                .position(|r| wmra_proto::sent_by(&h.source, r))
        });
    match role {
        Some(i) if rng.random_bool(0.9) => i,
        _ => rng.random_range(0..EVENT_ROLES.len()),
    }
}

/// The epoch of the storm's wrong-but-valid messages: older than any real run's.
const STALE_EPOCH: u64 = 1;

/// A header in the name of `role`'s storm instance, or (one time in ten) of another role's.
fn hdr(rng: &mut StdRng, role: &str, epoch: u64) -> Option<v1::Header> {
    let role = if rng.random_bool(0.1) { "cli" } else { role };
    Some(wmra_proto::header_in(&format!("{role}/storm"), epoch))
}

fn wrong_schema(role: &str) -> Option<v1::Header> {
    Some(v1::Header {
        schema: 999,
        source: format!("{role}/storm"),
        epoch: STALE_EPOCH,
    })
}

fn random_bytes(rng: &mut StdRng) -> Vec<u8> {
    let n = rng.random_range(0..200);
    (0..n).map(|_| rng.random()).collect()
}

fn bad_goal(rng: &mut StdRng) -> Vec<u8> {
    let mut g = v1::Goal {
        header: hdr(rng, "cli", STALE_EPOCH),
        id: rng.random_range(1_000_000..u64::MAX / 2),
        target: Some(to_vec3([0.2, 0.3, 0.25])),
        ..Default::default()
    };
    match rng.random_range(0..7) {
        0 => return random_bytes(rng),
        1 => g.header = wrong_schema("cli"),
        2 => g.target = Some(to_vec3([f64::NAN, 0.2, 0.2])),
        3 => g.id = 0,
        4 => g.duration = Some(-1.0),
        5 => g.planner = "no-such-planner".into(),
        _ => g.start_time = Some(f64::INFINITY),
    }
    wmra_proto::encode(&g)
}

fn bad_torque(rng: &mut StdRng, latest: Option<&(u64, u64, Vec<u8>)>) -> Vec<u8> {
    let (epoch, step) = latest.map_or((STALE_EPOCH, 0), |(e, s, _)| (*e, *s));
    let mut c = v1::TorqueCommand {
        header: hdr(rng, DYN, epoch),
        step,
        tau: vec![0.0; 4],
        ..Default::default()
    };
    match rng.random_range(0..7) {
        0 => return random_bytes(rng),
        1 => c.header = wrong_schema(DYN),
        // A stale step of the run's epoch.
        2 => c.step = step.saturating_sub(rng.random_range(1..100)),
        // A future step of the run's epoch.
        3 => c.step = step + rng.random_range(2..1000),
        // Another run's epoch, at the current step, absurd or NaN.
        4 => {
            c.header = hdr(rng, DYN, STALE_EPOCH);
            c.tau = vec![1e9, f64::NAN, 0.0, 0.0];
        }
        // A duplicate: the run's own last command, replayed.
        5 => {
            if let Some((_, _, bytes)) = latest {
                return bytes.clone();
            }
        }
        _ => {
            let later = epoch.wrapping_add(rng.random_range(1..1000));
            c.header = hdr(rng, DYN, later);
            c.tau = vec![0.0; 3];
        }
    }
    wmra_proto::encode(&c)
}

fn bad_other(rng: &mut StdRng, key: usize) -> Vec<u8> {
    if rng.random_bool(0.3) {
        return random_bytes(rng);
    }
    // The role that produces what goes on each key.
    let role = match key {
        0 | 2 | 4 => PLANT,
        1 => PLANNER,
        _ => "cli",
    };
    let bad = if rng.random_bool(0.3) {
        wrong_schema(role)
    } else {
        hdr(rng, role, STALE_EPOCH)
    };
    match key {
        // admission/default
        0 => wmra_proto::encode(&v1::Admission {
            header: bad,
            step: rng.random_range(0..100_000),
            t: 0.0,
            q: vec![f64::NAN; 4],
            qd: vec![0.0; 4],
            goal: None,
        }),
        // plan
        1 => wmra_proto::encode(&v1::PlanResult {
            header: bad,
            goal_id: rng.random_range(0..1000),
            step: rng.random_range(0..100_000),
            outcome: Some(v1::plan_result::Outcome::Trajectory(v1::Trajectory {
                segments: vec![v1::Segment {
                    t0: 0.0,
                    duration: 0.0,
                    joints: vec![
                        v1::Polynomial {
                            coeffs: vec![f64::NAN; 7],
                        };
                        4
                    ],
                }],
                target_q: vec![0.0; 4],
            })),
            info: None,
        }),
        // state
        2 => wmra_proto::encode(&v1::JointState {
            header: bad,
            step: rng.random_range(0..1_000_000),
            t: 0.0,
            q: if rng.random_bool(0.5) {
                vec![f64::NAN; 4]
            } else {
                vec![0.0; 4]
            },
            qd: vec![0.0; 4],
            ..Default::default()
        }),
        // event
        // event: nonsense, or the plant's words about goal 1 of an earlier run
        3 if rng.random_bool(0.5) => wmra_proto::encode(&v1::Event {
            header: hdr(rng, PLANT, STALE_EPOCH),
            severity: v1::Severity::Error as i32,
            source: PLANT.into(),
            code: ["goal_refused", "goal_rejected", "run_failed"][rng.random_range(0..3)].into(),
            message: "storm".into(),
            goal_id: 1,
            ..Default::default()
        }),
        3 => wmra_proto::encode(&v1::Event {
            header: bad,
            severity: 7,
            source: "storm".into(),
            code: "storm".into(),
            message: "x".repeat(rng.random_range(0..100)),
            ..Default::default()
        }),
        // clock
        4 => wmra_proto::encode(&v1::ClockStatus {
            header: bad,
            phase: v1::ClockPhase::Finished as i32,
            step: rng.random_range(0..100),
            reason: "storm".into(),
            ..Default::default()
        }),
        // control: commands that are not commands
        _ => wmra_proto::encode(&v1::ClockControl {
            header: hdr(rng, "cli", STALE_EPOCH),
            command: rng.random_range(4..1000),
        }),
    }
}

/// A PlanResult for [`PLAN_GOAL`] in the run's `epoch` that misses one address, and whether it
/// goes on the goal's planner's key (`plan/default`; else on `plan/torque`).
fn bad_plan(rng: &mut StdRng, epoch: u64) -> (bool, Vec<u8>) {
    let (goal_id, step) = PLAN_GOAL;
    // Half a valid plan (holding another posture for 1 s), half one that breaks a field rule.
    let (value, duration) = if rng.random_bool(0.5) {
        (rng.random_range(0.1..0.9), 1.0)
    } else {
        (f64::NAN, -1.0)
    };
    let mut header = wmra_proto::header_in("planner/default", epoch);
    let mut r = v1::PlanResult {
        header: None,
        goal_id,
        step,
        outcome: Some(v1::plan_result::Outcome::Trajectory(v1::Trajectory {
            segments: vec![v1::Segment {
                t0: 0.0,
                duration,
                joints: vec![
                    v1::Polynomial {
                        coeffs: vec![value],
                    };
                    4
                ],
            }],
            target_q: vec![value; 4],
        })),
        info: None,
    };
    let mut own_key = true;
    match rng.random_range(0..5) {
        0 => header.schema = 1,
        1 => header.epoch = epoch.saturating_sub(rng.random_range(1..1000)),
        2 => r.step = step + rng.random_range(1..1000),
        // Another planner: on the goal's planner's key, or on its own.
        3 => {
            header.source = "planner/torque".into();
            own_key = rng.random_bool(0.5);
        }
        _ => header.source = "cli/storm".into(),
    }
    r.header = Some(header);
    (own_key, wmra_proto::encode(&r))
}

/// Publish the storm on `topics`' keys at about `rate` messages per second until `stop`, from
/// `seed`. With [`Kinds::Torques`] and [`Kinds::All`] it follows the run's torque stream to
/// replay it and to aim at steps near the current one; [`Kinds::Plans`] aims at the run's
/// `epoch` (as a client learns it, `routed::Client::epoch`; else from the torque stream, and
/// nothing is sent before it is known). Returns what it sent.
pub async fn storm(
    session: &zenoh::Session,
    topics: &Topics,
    epoch: Option<u64>,
    kinds: Kinds,
    rate: f64,
    seed: u64,
    stop: StormStop,
) -> anyhow::Result<StormCounts> {
    let declare = |key: String| async move {
        session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Drop)
            .await
            .map_err(|e| anyhow::anyhow!("storm: declare publisher {key}: {e}"))
    };
    let goal = declare(topics.goal()).await?;
    let torque = declare(topics.torque()).await?;
    let others = [
        declare(topics.admission("default")).await?,
        declare(topics.plan("default")).await?,
        declare(topics.state()).await?,
        declare(topics.event_from(PLANT)).await?,
        declare(topics.clock()).await?,
        declare(topics.control()).await?,
    ];
    // Events go on the key of the role they name (on an open bus anyone can), one in ten on
    // another role's key (refused: `foreign_source`).
    let planner_events = EVENT_ROLES
        .iter()
        .position(|r| *r == PLANNER)
        .unwrap_or_default();
    let mut event_pubs = Vec::new();
    for role in EVENT_ROLES {
        event_pubs.push(declare(topics.event_from(role)).await?);
    }
    // The recorder's copies of the control path: under `All`, half the bad states and torques
    // go there.
    let record_state = declare(topics.record_state()).await?;
    let record_torque = declare(topics.record_torque()).await?;
    let torques = session
        .declare_subscriber(topics.torque())
        .with(zenoh::handlers::RingChannel::new(1))
        .await
        .map_err(|e| anyhow::anyhow!("storm: subscribe {}: {e}", topics.torque()))?;
    let mut epoch = epoch;
    // Another planner's own key (a planner that is not the goal's, speaking in its own name).
    let other_plan = declare(topics.plan("torque")).await?;
    let mut rng = StdRng::seed_from_u64(seed);
    let mut counts = StormCounts::default();
    let mut latest: Option<(u64, u64, Vec<u8>)> = None;
    let started = Instant::now();
    let tick = Duration::from_millis(2);
    let per_tick = rate * tick.as_secs_f64();
    let mut owed = 0.0f64;
    let mut next = tokio::time::Instant::now();
    while !stop.stopped() {
        // The run's latest torque command (from the run or from the storm's own replays).
        while let Ok(Some(s)) = torques.try_recv() {
            let bytes = s.payload().to_bytes().to_vec();
            if let Ok(c) = wmra_proto::decode::<v1::TorqueCommand>(&bytes) {
                let e = wmra_proto::epoch_of(&c);
                if e != STALE_EPOCH && latest.as_ref().is_none_or(|(_, k, _)| c.step >= *k) {
                    latest = Some((e, c.step, bytes));
                }
            }
        }
        if epoch.is_none() {
            epoch = latest.as_ref().map(|(e, _, _)| *e);
        }
        owed += per_tick;
        while owed >= 1.0 {
            owed -= 1.0;
            let which = match kinds {
                Kinds::Goals => 0,
                Kinds::Torques => 1,
                Kinds::Plans => 8,
                // `event` is `others[3]`.
                Kinds::Events | Kinds::PlannerEvents => 5,
                Kinds::All => rng.random_range(0..8),
            };
            let (publ, bytes) = match which {
                8 => {
                    // Aimed at the run's own epoch: nothing to aim at until it is known.
                    let Some(e) = epoch else {
                        owed = 0.0;
                        break;
                    };
                    counts.plans += 1;
                    let (own_key, bytes) = bad_plan(&mut rng, e);
                    (if own_key { &others[1] } else { &other_plan }, bytes)
                }
                0 => {
                    counts.goals += 1;
                    (&goal, bad_goal(&mut rng))
                }
                1 => {
                    counts.torques += 1;
                    (&torque, bad_torque(&mut rng, latest.as_ref()))
                }
                k => (&others[k - 2], bad_other(&mut rng, k - 2)),
            };
            let publ = match which {
                1 if kinds == Kinds::All && rng.random_bool(0.5) => &record_torque,
                4 if kinds == Kinds::All && rng.random_bool(0.5) => &record_state,
                5 if kinds == Kinds::PlannerEvents => &event_pubs[planner_events],
                5 => &event_pubs[event_key(&mut rng, &bytes)],
                _ => publ,
            };
            publ.put(bytes)
                .await
                .map_err(|e| anyhow::anyhow!("storm: put on {}: {e}", publ.key_expr()))?;
            counts.sent += 1;
            *counts.keys.entry(publ.key_expr().to_string()).or_default() += 1;
        }
        next += tick;
        tokio::time::sleep_until(next).await;
    }
    counts.seconds = started.elapsed().as_secs_f64();
    Ok(counts)
}
