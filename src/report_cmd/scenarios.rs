//! The data of the report that is planned, not simulated: Pos1 and Pos2 against Table 2, the
//! two motions to Pos2 (the paper's with every limit off, and one within the limits), and the
//! track-vs-fixed-base comparison, each with the inverse dynamics along its plan.

use anyhow::{anyhow, bail, Context};
use wmra_model::chain::Chain;
use wmra_model::ik::{self, IkOptions, TrackPolicy};
use wmra_model::{dynamics, kinematics, Model, Vector3, Vector4, Vector5, Y_B};
use wmra_proto::v1;
use wmra_report::{Comparison, PointCheck, Trace};

use super::{ReportArgs, COMPARE_FROM, COMPARE_TO, POS1, POS2};

pub(super) fn fk(model: &Model, q: &Vector4<f64>) -> Vector3<f64> {
    kinematics::tool_position(model, q)
}

/// The first four coordinates (the services' joint vectors hold five slots).
pub(super) fn v4(q: &Vector5<f64>) -> Vector4<f64> {
    Vector4::new(q[0], q[1], q[2], q[3])
}

/// A 4-DOF joint vector in the services' five slots (z_b = 0).
pub(super) fn v5(q: &Vector4<f64>) -> Vector5<f64> {
    Vector5::new(q[0], q[1], q[2], q[3], 0.0)
}

pub(super) fn point_check(model: &Model, name: &str, p: [f64; 3]) -> anyhow::Result<PointCheck> {
    let target = Vector3::from(p);
    let free = model.without_limits();
    let feasible_in_limits = ik::feasible_track(model, &target, true)
        .with_context(|| format!("{name}: track search"))?;
    let feasible_no_limits = ik::feasible_track(&free, &target, false)
        .with_context(|| format!("{name}: track search, limits off"))?;
    let in_limits = ik::solve(model, &target, &IkOptions::default()).map_err(|e| e.to_string());
    let no_limits = ik::solve(
        &free,
        &target,
        &IkOptions {
            limits: false,
            track: TrackPolicy::Nearest(0.0),
        },
    )
    .ok();
    Ok(PointCheck {
        name: name.to_string(),
        target,
        feasible_in_limits,
        feasible_no_limits,
        in_limits,
        no_limits,
    })
}

/// One motion to Pos2, ready to plan and run.
pub(super) struct Setup {
    pub(super) key: &'static str,
    pub(super) title: &'static str,
    pub(super) description: String,
    pub(super) limits: bool,
    /// The model every service uses (limits off for the paper's run).
    pub(super) model: Model,
    pub(super) start_q: Vector4<f64>,
    pub(super) options: v1::GoalOptions,
    pub(super) plan: wmra_planner::Plan,
}

fn goal(target: [f64; 3], duration: f64, options: v1::GoalOptions) -> v1::Goal {
    v1::Goal {
        header: None,
        id: 1,
        target: Some(wmra_proto::check::to_vec3(target)),
        duration: Some(duration),
        planner: String::new(),
        options: Some(options),
        start_time: Some(0.0),
        via: Vec::new(),
    }
}

fn plan(
    model: &Model,
    start_q: &Vector4<f64>,
    target: [f64; 3],
    duration: f64,
    options: v1::GoalOptions,
) -> anyhow::Result<wmra_planner::Plan> {
    wmra_planner::plan(
        &Chain::straight(model.clone()),
        &wmra_planner::Params::default(),
        &goal(target, duration, options),
        &wmra_planner::Start::at_rest(0.0, v5(start_q)),
    )
    .map_err(|r| anyhow!("planning to {target:?} from {start_q:?}: {r}"))
}

/// The paper's example: every limit off, from Pos1's pose.
pub(super) fn paper_setup(model: &Model, args: &ReportArgs) -> anyhow::Result<Setup> {
    let free = model.without_limits();
    let start_q = ik::solve(
        &free,
        &Vector3::from(POS1),
        &IkOptions {
            limits: false,
            track: TrackPolicy::Nearest(0.0),
        },
    )
    .map_err(|e| anyhow!("Pos1 with the limits off: {e}"))?;
    let options = v1::GoalOptions {
        ignore_limits: true,
        track_policy: v1::TrackPolicy::Nearest as i32,
        track_position: None,
        path: v1::PathKind::Cubic as i32,
        rail_position: None,
    };
    let plan = plan(&free, &start_q, POS2, args.duration, options)?;
    let description = format!(
        "reproduces the paper's figure: the limits off in the IK, the planner and the plant \
         (whose end stops would otherwise hold the arm inside them), from Pos1's pose {} to \
         Pos2, the track position chosen by the planner's default policy (nearest to the start: \
         y_b = {:.5} m).",
        wmra_report::page::pose(&start_q),
        plan.target_q[Y_B]
    );
    Ok(Setup {
        key: "paper",
        title: "paper's example (limits off)",
        description,
        limits: false,
        model: free,
        start_q,
        options,
        plan,
    })
}

/// The same goal under Table 2: from the in-limit pose nearest to Pos1's solution, to the
/// middle of Pos2's widest feasible track interval.
pub(super) fn limits_setup(
    model: &Model,
    args: &ReportArgs,
    checks: &[PointCheck],
) -> anyhow::Result<Setup> {
    let pos1 = checks
        .iter()
        .find(|c| c.name == "Pos1")
        .context("no Pos1 check")?;
    let pos2 = checks
        .iter()
        .find(|c| c.name == "Pos2")
        .context("no Pos2 check")?;
    let (start_q, start_text) = match (&pos1.in_limits, pos1.no_limits) {
        (Ok(q), _) => (*q, "from Pos1's in-limit pose".to_string()),
        (Err(_), Some(q)) => {
            let lim = model.limits().position;
            let clamped = Vector4::from_fn(|i, _| lim[i].clamp(q[i]));
            let tool = fk(model, &clamped);
            (
                clamped,
                format!(
                    "from the in-limit pose nearest to Pos1's (limits-off) solution, each joint \
                     clamped into Table 2 (the tool at {}, {:.1} mm from Pos1)",
                    wmra_report::page::point(&tool),
                    (tool - pos1.target).norm() * 1e3
                ),
            )
        }
        (Err(e), None) => bail!("Pos1 is out of reach even with the limits off ({e})"),
    };
    let widest = pos2
        .feasible_in_limits
        .iter()
        .max_by(|a, b| a.span().total_cmp(&b.span()))
        .ok_or_else(|| anyhow!("Pos2 is reachable within the limits from no track position"))?;
    let y_b = widest.mid();
    let options = v1::GoalOptions {
        ignore_limits: false,
        track_policy: v1::TrackPolicy::Fixed as i32,
        track_position: Some(y_b),
        path: v1::PathKind::Cubic as i32,
        rail_position: None,
    };
    let plan = plan(model, &start_q, POS2, args.duration, options)?;
    let intervals = pos2.feasible_in_limits.len();
    let description = format!(
        "the same goal under the limits (IK, planner, plant end stops), {start_text}, to Pos2 \
         with the track at the middle of {} [{:.5}, {:.5}] m from which it is reachable in \
         limits: y_b = {y_b:.5} m, for margin to the joint limits that bound the interval (the \
         planner's default, nearest to the start, would end at the interval's end, a joint on \
         its limit).",
        if intervals == 1 {
            "the only interval".to_string()
        } else {
            format!("the widest of {intervals} intervals")
        },
        widest.min,
        widest.max
    );
    Ok(Setup {
        key: "limits",
        title: "within Table 2 limits",
        description,
        limits: true,
        model: model.clone(),
        start_q,
        options,
        plan,
    })
}

/// `trajectory` sampled at `k dt` for `k = 0 ..= round(duration / dt)`, with the inverse
/// dynamics (eq. 31) along it.
pub(super) fn planned_trace(
    model: &Model,
    trajectory: &wmra_model::trajectory::Trajectory,
    dt: f64,
    duration: f64,
) -> Trace {
    let n = (duration / dt).round() as usize;
    let mut tr = Trace::default();
    for k in 0..=n {
        let t = k as f64 * dt;
        let s = trajectory.sample(t);
        let (q, qd, qdd) = (v4(&s.q), v4(&s.qd), v4(&s.qdd));
        tr.t.push(t);
        tr.q.push(q);
        tr.tau
            .push(dynamics::inverse_dynamics(model, &q, &qd, &qdd));
        tr.tool.push(fk(model, &q));
    }
    tr
}

/// The paper's closing claim put to the test: one tool task (move the tool 20 cm along the
/// chair's side, [`COMPARE_FROM`] → [`COMPARE_TO`]), on a fixed base (track held) and with the
/// carriage following the tool (the track does the sideways motion, the arm keeps its pose),
/// both planned by the planner with the paper's cubic under Table 2; inverse dynamics along
/// each.
pub(super) fn comparison(model: &Model, args: &ReportArgs) -> anyhow::Result<Comparison> {
    let from = Vector3::from(COMPARE_FROM);
    let to = Vector3::from(COMPARE_TO);
    let base = model.limits().position[Y_B].clamp(0.0);
    let from_q = ik::solve(
        model,
        &from,
        &IkOptions {
            limits: true,
            track: TrackPolicy::Fixed(base),
        },
    )
    .map_err(|e| anyhow!("the task's start {}: {e}", wmra_report::page::point(&from)))?;
    let moved = base + (to.y - from.y);
    let opts = |y: f64| v1::GoalOptions {
        ignore_limits: false,
        track_policy: v1::TrackPolicy::Fixed as i32,
        track_position: Some(y),
        path: v1::PathKind::Cubic as i32,
        rail_position: None,
    };
    let d = args.compare_duration;
    let fixed_plan = plan(model, &from_q, COMPARE_TO, d, opts(base))
        .context("the fixed base cannot do the task")?;
    let track_plan = plan(model, &from_q, COMPARE_TO, d, opts(moved))
        .context("the track variant cannot do the task")?;
    let fixed = planned_trace(model, &fixed_plan.trajectory, args.dt, d);
    let track = planned_trace(model, &track_plan.trajectory, args.dt, d);
    let mut still = Trace::default();
    for &t in &track.t {
        let s = track_plan.trajectory.sample(t);
        let (mut q, mut qd, mut qdd) = (v4(&s.q), v4(&s.qd), v4(&s.qdd));
        q[Y_B] = base;
        qd[Y_B] = 0.0;
        qdd[Y_B] = 0.0;
        still.t.push(t);
        still.q.push(q);
        still
            .tau
            .push(dynamics::inverse_dynamics(model, &q, &qd, &qdd));
        still.tool.push(fk(model, &q));
    }
    let description = format!(
        "The task: carry the tool 20 cm along the side of the chair at constant height and \
         distance, a reach both variants can make within Table 2. Both start from the same pose \
         {} and are planned by the planner (the paper's cubic, limits on). **Fixed base**: the \
         carriage is held at y_b = {base:.3} m, so the arm turns and reconfigures (end pose {}). \
         **Track moving**: the carriage follows the tool to y_b = {moved:.3} m and the arm keeps \
         its pose (end pose {}). Both are evaluated by inverse dynamics along the plan. The third \
         row keeps the track variant's arm motion but holds the carriage still: the difference \
         to the track row is what the carriage's acceleration itself costs the arm.",
        wmra_report::page::pose(&from_q),
        wmra_report::page::pose(&v4(&fixed_plan.target_q)),
        wmra_report::page::pose(&v4(&track_plan.target_q)),
    );
    Ok(Comparison {
        description,
        from,
        to,
        duration: d,
        fixed,
        track,
        carriage_still: still,
    })
}
