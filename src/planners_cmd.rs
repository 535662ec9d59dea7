//! `wmra planners`: the planners alive on a run (their liveliness tokens) and what each accepts
//! (its `PlannerInfo`, queried on `planners/*`).

use std::collections::BTreeMap;
use std::time::Duration;

use wmra_bus::{Liveness, ZenohArgs};
use wmra_proto::topics::service;
use wmra_proto::v1;

/// Arguments of `wmra planners`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlannersArgs {
    /// Zenoh flags and the run id.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Seconds to listen for tokens and answers, (0, 60].
    #[arg(long, default_value_t = 2.0, value_name = "SECONDS", value_parser = crate::args::f64_in(0.0, 60.0, true))]
    pub wait: f64,
    /// One JSON object per planner instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// One planner as seen on the bus.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PlannerEntry {
    /// Name (Goal.planner).
    pub name: String,
    /// Its liveliness token was seen.
    pub alive: bool,
    /// What it says it accepts (None: it did not answer `planners/<name>`).
    pub description: Option<String>,
    /// Path kinds, by name.
    pub path_kinds: Vec<String>,
    /// Track policies, by name.
    pub track_policies: Vec<String>,
    /// Via points honoured.
    pub via_points: Option<bool>,
    /// Goal.duration honoured.
    pub fixed_duration: Option<bool>,
}

/// Collect the planners of the run `zenoh` names.
pub async fn list(zenoh: &ZenohArgs, wait: Duration) -> anyhow::Result<Vec<PlannerEntry>> {
    let topics = zenoh.topics()?;
    let session = zenoh.open().await?;
    let result = async {
        let mut live = Liveness::watch(&session, topics.alive_any(service::PLANNER)).await?;
        let _ = live.wait_any(wait).await?;
        tokio::time::sleep(Duration::from_millis(100)).await;
        live.poll();
        let mut out: BTreeMap<String, PlannerEntry> = BTreeMap::new();
        for key in live.alive() {
            if let Some(name) = key.rsplit('/').next() {
                out.insert(name.to_string(), entry(name, true));
            }
        }
        let answers =
            wmra_bus::query_all::<v1::PlannerInfo>(&session, &topics.planner_info_all(), wait)
                .await?;
        for ev in answers.refused {
            tracing::warn!("{}", ev.message);
        }
        for info in answers.ok {
            let alive = out.get(&info.name).is_some_and(|e| e.alive);
            let e = out
                .entry(info.name.clone())
                .or_insert_with(|| entry(&info.name, alive));
            fill(e, &info);
        }
        anyhow::Ok(out.into_values().collect())
    }
    .await;
    let _ = session.close().await;
    result
}

fn entry(name: &str, alive: bool) -> PlannerEntry {
    PlannerEntry {
        name: name.to_string(),
        alive,
        description: None,
        path_kinds: Vec::new(),
        track_policies: Vec::new(),
        via_points: None,
        fixed_duration: None,
    }
}

fn fill(e: &mut PlannerEntry, info: &v1::PlannerInfo) {
    e.description = Some(info.description.clone());
    e.path_kinds = info
        .path_kinds
        .iter()
        .map(|k| match v1::PathKind::try_from(*k) {
            Ok(v1::PathKind::Cubic) => "cubic".to_string(),
            Ok(v1::PathKind::Quintic) => "quintic".to_string(),
            Err(_) => format!("unknown({k})"),
        })
        .collect();
    e.track_policies = info
        .track_policies
        .iter()
        .map(|k| match v1::TrackPolicy::try_from(*k) {
            Ok(v1::TrackPolicy::Nearest) => "nearest".to_string(),
            Ok(v1::TrackPolicy::Fixed) => "fixed".to_string(),
            Ok(v1::TrackPolicy::Manipulability) => "manipulability".to_string(),
            Err(_) => format!("unknown({k})"),
        })
        .collect();
    e.via_points = Some(info.via_points);
    e.fixed_duration = Some(info.fixed_duration);
}

/// The table `wmra planners` prints.
pub fn table(entries: &[PlannerEntry]) -> String {
    if entries.is_empty() {
        return "no planner is alive on this run\n".to_string();
    }
    let mut s = String::new();
    for e in entries {
        let yn = |b: Option<bool>| match b {
            Some(true) => "yes",
            Some(false) => "no",
            None => "?",
        };
        s.push_str(&format!(
            "{}{}\n  paths: {}; track policies: {}; via points: {}; fixed duration: {}\n  {}\n",
            e.name,
            if e.alive {
                ""
            } else {
                " (no liveliness token)"
            },
            if e.path_kinds.is_empty() {
                "?".to_string()
            } else {
                e.path_kinds.join(", ")
            },
            if e.track_policies.is_empty() {
                "?".to_string()
            } else {
                e.track_policies.join(", ")
            },
            yn(e.via_points),
            yn(e.fixed_duration),
            e.description
                .as_deref()
                .unwrap_or("(it does not answer planners/<name>: no description)"),
        ));
    }
    s
}
