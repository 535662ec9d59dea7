//! One FMU instance, in safe Rust: its parameters and inputs by value reference, the FMI
//! state machine (instantiated, initialisation, stepping, terminated), `doStep` over whole
//! control periods, and its state as a value (FMI's get/set FMU state). The C functions of
//! [`crate::ffi`] are a thin layer over this.

use std::path::Path;

use wmra_bus::ServiceParams as _;
use wmra_model::chain::integrator::{plant_step, ChainEndStops, ChainState};
use wmra_model::chain::Chain;
use wmra_model::Vector5;
use wmra_proto::v1;
use wmra_sim::fused::{Loop, Turn};
use wmra_sim::RunOptions;

use crate::description::{self, Causality, Defaults, Kind, Slot, Type, Variable};

/// The model file inside the FMU's `resources/`.
pub const MODEL_RESOURCE: &str = "model.toml";

/// What an FMI call could not do (the logger gets the text; the call returns fmi2Error).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FmuError {
    /// The GUID or the resources are not this binary's.
    #[error("{0}")]
    Instantiate(String),
    /// A value reference this unit does not have, or of another type.
    #[error("{0}")]
    Variable(String),
    /// A value out of its bounds (names the variable and the bound).
    #[error("{0}")]
    Value(String),
    /// A call in a state that does not allow it.
    #[error("{0}")]
    State(String),
    /// A communication step that is not a whole number of control periods, or at another time.
    #[error("{0}")]
    Step(String),
    /// The simulation failed (the dynamics, or a core's refusal).
    #[error("{0}")]
    Run(String),
}

/// How much a message for the master's logger matters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// Logged when the master turned debug logging on (fmi2OK).
    Info,
    /// Always logged (fmi2Warning): the run ended without reaching its goal.
    Warning,
}

/// Where the instance stands in FMI's state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// After fmi2Instantiate or fmi2Reset: parameters may be set.
    Instantiated,
    /// Between fmi2EnterInitializationMode and fmi2ExitInitializationMode.
    Initializing,
    /// Stepping.
    Stepping,
    /// After fmi2Terminate.
    Terminated,
    /// After an error in a step: only reads, reset and free.
    Failed,
}

/// What a value reference names, copied out of the table (its index, slot and causality).
#[derive(Debug, Clone, Copy)]
struct Key {
    index: usize,
    slot: Slot,
    causality: Causality,
}

/// Parameter and input values.
#[derive(Debug, Clone, PartialEq)]
struct Values {
    q0: [f64; 5],
    dt: f64,
    substeps: i32,
    tau: [f64; 5],
    goal: [f64; 3],
    duration: f64,
    path: v1::PathKind,
    track_policy: v1::TrackPolicy,
    track: f64,
    rail: f64,
    ignore_limits: bool,
}

impl Values {
    fn of(d: &Defaults) -> Self {
        Self {
            q0: d.q0,
            dt: d.dt,
            substeps: i32::try_from(d.substeps).unwrap_or(i32::MAX),
            tau: [0.0; 5],
            goal: d.goal,
            duration: d.duration,
            path: description::PATH_KINDS[0].1,
            track_policy: description::TRACK_POLICIES[0].1,
            track: 0.0,
            rail: 0.0,
            ignore_limits: false,
        }
    }
}

/// The plant unit's simulation: the plant's own step (RK4 and the end stops).
#[derive(Debug, Clone)]
struct PlantSim {
    stops: ChainEndStops,
    substeps: u32,
    state: ChainState,
}

/// The closed loop's: the fused run's cores, one control period at a time.
#[derive(Debug, Clone)]
struct LoopSim {
    run: Box<Loop>,
    /// The run's outcome once it ended: (success, reason).
    ended: Option<(bool, String)>,
}

#[derive(Debug, Clone)]
enum Sim {
    Plant(PlantSim),
    Loop(LoopSim),
}

/// One instance.
#[derive(Debug, Clone)]
pub struct Unit {
    kind: Kind,
    chain: Chain,
    vars: Vec<Variable>,
    defaults: Values,
    values: Values,
    phase: Phase,
    /// Built from the parameters at the end of initialisation (or for a read during it).
    sim: Option<Sim>,
    start_time: f64,
    /// Control periods stepped.
    steps: u64,
    /// Messages for the logger, taken by [`Unit::take_log`].
    log: Vec<(Level, String)>,
}

/// An instance's whole state (FMI's FMU state).
#[derive(Debug, Clone)]
pub struct Snapshot(Box<Unit>);

impl Unit {
    /// The instance of the unit `guid` names, on the model file in `resources`.
    pub fn instantiate(guid: &str, resources: &Path) -> Result<Self, FmuError> {
        let kind = description::kind_of_guid(guid).ok_or_else(|| {
            FmuError::Instantiate(format!(
                "fmuGUID {guid:?} names neither wmra_plant nor wmra_closed_loop"
            ))
        })?;
        let path = resources.join(MODEL_RESOURCE);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            FmuError::Instantiate(format!(
                "the model file {} (fmuResourceLocation): {e}",
                path.display()
            ))
        })?;
        let want = description::guid(kind, &text);
        if want != guid {
            return Err(FmuError::Instantiate(format!(
                "fmuGUID {guid} is not this FMU's ({want} for {} and this binary): \
                 the modelDescription.xml, the resources and the binary must come from one \
                 `wmra fmu`",
                path.display()
            )));
        }
        let chain = Chain::from_toml_str(&text)
            .map_err(|e| FmuError::Instantiate(format!("{}: {e}", path.display())))?;
        Ok(Self::new(kind, chain))
    }

    /// An instance of `kind` on `chain`.
    pub fn new(kind: Kind, chain: Chain) -> Self {
        let d = Defaults::of(&chain);
        let vars = description::variables(kind, &chain, &d);
        let values = Values::of(&d);
        Self {
            kind,
            chain,
            vars,
            defaults: values.clone(),
            values,
            phase: Phase::Instantiated,
            sim: None,
            start_time: 0.0,
            steps: 0,
            log: Vec::new(),
        }
    }

    /// Its unit.
    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// Its variables, in value-reference order.
    pub fn variables(&self) -> &[Variable] {
        &self.vars
    }

    /// Where it stands.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Messages for the logger since the last call.
    pub fn take_log(&mut self) -> Vec<(Level, String)> {
        std::mem::take(&mut self.log)
    }

    /// Its time, s: the start time plus the control periods stepped.
    pub fn time(&self) -> f64 {
        self.start_time + self.steps as f64 * self.values.dt
    }

    /// fmi2SetupExperiment: the start time (the stop time and tolerance change nothing).
    pub fn setup_experiment(&mut self, start_time: f64) -> Result<(), FmuError> {
        self.expect(&[Phase::Instantiated], "fmi2SetupExperiment")?;
        if !start_time.is_finite() {
            return Err(FmuError::Value(format!(
                "startTime = {start_time}: must be finite"
            )));
        }
        self.start_time = start_time;
        Ok(())
    }

    /// fmi2EnterInitializationMode.
    pub fn enter_initialization(&mut self) -> Result<(), FmuError> {
        self.expect(&[Phase::Instantiated], "fmi2EnterInitializationMode")?;
        self.phase = Phase::Initializing;
        Ok(())
    }

    /// fmi2ExitInitializationMode: the simulation from the parameters, at its first state.
    pub fn exit_initialization(&mut self) -> Result<(), FmuError> {
        self.expect(&[Phase::Initializing], "fmi2ExitInitializationMode")?;
        self.built()?;
        self.phase = Phase::Stepping;
        Ok(())
    }

    /// fmi2Terminate.
    pub fn terminate(&mut self) -> Result<(), FmuError> {
        self.expect(&[Phase::Stepping, Phase::Failed], "fmi2Terminate")?;
        self.phase = Phase::Terminated;
        Ok(())
    }

    /// fmi2Reset: back to just instantiated, every value at its start.
    pub fn reset(&mut self) {
        self.values = self.defaults.clone();
        self.phase = Phase::Instantiated;
        self.sim = None;
        self.start_time = 0.0;
        self.steps = 0;
    }

    /// fmi2GetFMUstate.
    pub fn snapshot(&self) -> Snapshot {
        let mut u = self.clone();
        u.log.clear();
        Snapshot(Box::new(u))
    }

    /// fmi2SetFMUstate: the state of `s`, which must be of this unit on this model.
    pub fn restore(&mut self, s: &Snapshot) -> Result<(), FmuError> {
        if s.0.kind != self.kind || s.0.vars != self.vars {
            return Err(FmuError::State(format!(
                "fmi2SetFMUstate: the state is of {} with {} variables, this instance is {} \
                 with {}",
                s.0.kind.identifier(),
                s.0.vars.len(),
                self.kind.identifier(),
                self.vars.len()
            )));
        }
        let log = std::mem::take(&mut self.log);
        *self = (*s.0).clone();
        self.log = log;
        Ok(())
    }

    fn expect(&self, phases: &[Phase], call: &str) -> Result<(), FmuError> {
        if phases.contains(&self.phase) {
            Ok(())
        } else {
            Err(FmuError::State(format!(
                "{call} is not allowed in state {:?} (allowed in {phases:?})",
                self.phase
            )))
        }
    }

    fn variable(&self, vr: u32, ty: Type) -> Result<Key, FmuError> {
        let v = self.vars.get(vr as usize).ok_or_else(|| {
            FmuError::Variable(format!(
                "value reference {vr}: {} has value references 0..={}",
                self.kind.identifier(),
                self.vars.len().saturating_sub(1)
            ))
        })?;
        if v.ty != ty {
            return Err(FmuError::Variable(format!(
                "value reference {vr} is {}, a {:?}, not a {ty:?}",
                v.name, v.ty
            )));
        }
        Ok(Key {
            index: vr as usize,
            slot: v.slot,
            causality: v.causality,
        })
    }

    /// May `v` be set now? Parameters before initialisation ends; inputs any time before
    /// the end.
    fn settable(&self, v: Key) -> Result<(), FmuError> {
        let ok = match v.causality {
            Causality::Parameter => {
                matches!(self.phase, Phase::Instantiated | Phase::Initializing)
            }
            Causality::Input => matches!(
                self.phase,
                Phase::Instantiated | Phase::Initializing | Phase::Stepping
            ),
            Causality::Output => false,
        };
        if ok {
            Ok(())
        } else {
            Err(FmuError::State(format!(
                "{} is {}: it cannot be set in state {:?}",
                self.vars[v.index].name,
                match v.causality {
                    Causality::Parameter => "a fixed parameter",
                    Causality::Input => "an input",
                    Causality::Output => "an output",
                },
                self.phase
            )))
        }
    }

    /// fmi2SetReal of one variable.
    pub fn set_real(&mut self, vr: u32, x: f64) -> Result<(), FmuError> {
        let v = self.variable(vr, Type::Real)?;
        self.settable(v)?;
        if !x.is_finite() {
            return Err(FmuError::Value(format!(
                "{} = {x}: must be finite",
                self.vars[v.index].name
            )));
        }
        let vals = &mut self.values;
        match v.slot {
            Slot::Q0(i) => vals.q0[i] = x,
            Slot::Dt => vals.dt = x,
            Slot::Tau(i) => vals.tau[i] = x,
            Slot::Goal(i) => vals.goal[i] = x,
            Slot::Duration => vals.duration = x,
            Slot::Track => vals.track = x,
            Slot::Rail => vals.rail = x,
            _ => {
                return Err(FmuError::Variable(format!(
                    "{} cannot be set",
                    self.vars[v.index].name
                )))
            }
        }
        if v.causality == Causality::Parameter {
            self.sim = None;
        }
        Ok(())
    }

    /// fmi2SetInteger of one variable.
    pub fn set_integer(&mut self, vr: u32, x: i32) -> Result<(), FmuError> {
        let v = self.variable(vr, Type::Integer)?;
        self.settable(v)?;
        match v.slot {
            Slot::Substeps => self.values.substeps = x,
            _ => {
                return Err(FmuError::Variable(format!(
                    "{} cannot be set",
                    self.vars[v.index].name
                )))
            }
        }
        self.sim = None;
        Ok(())
    }

    /// fmi2SetBoolean of one variable.
    pub fn set_boolean(&mut self, vr: u32, x: bool) -> Result<(), FmuError> {
        let v = self.variable(vr, Type::Boolean)?;
        self.settable(v)?;
        match v.slot {
            Slot::IgnoreLimits => self.values.ignore_limits = x,
            _ => {
                return Err(FmuError::Variable(format!(
                    "{} cannot be set",
                    self.vars[v.index].name
                )))
            }
        }
        self.sim = None;
        Ok(())
    }

    /// fmi2SetString of one variable.
    pub fn set_string(&mut self, vr: u32, x: &str) -> Result<(), FmuError> {
        let v = self.variable(vr, Type::String)?;
        self.settable(v)?;
        let name = &self.vars[v.index].name;
        match v.slot {
            Slot::Path => self.values.path = description::choice(name, description::PATH_KINDS, x)?,
            Slot::TrackPolicy => {
                self.values.track_policy =
                    description::choice(name, description::TRACK_POLICIES, x)?
            }
            _ => return Err(FmuError::Variable(format!("{name} cannot be set"))),
        }
        self.sim = None;
        Ok(())
    }

    /// fmi2GetReal of one variable.
    pub fn get_real(&mut self, vr: u32) -> Result<f64, FmuError> {
        let v = self.variable(vr, Type::Real)?;
        let vals = &self.values;
        Ok(match v.slot {
            Slot::Q0(i) => vals.q0[i],
            Slot::Dt => vals.dt,
            Slot::Goal(i) => vals.goal[i],
            Slot::Duration => vals.duration,
            Slot::Track => vals.track,
            Slot::Rail => vals.rail,
            Slot::Tau(i) if self.kind == Kind::Plant => vals.tau[i],
            Slot::Tau(i) => match self.built()? {
                Sim::Loop(l) => l.run.command().map_or(0.0, |c| c.tau[i]),
                Sim::Plant(_) => 0.0,
            },
            Slot::Q(i) => self.state()?.q[i],
            Slot::Qd(i) => self.state()?.qd[i],
            Slot::Tool(i) => {
                let q = self.state()?.q;
                self.chain.tool_position(&q)[i]
            }
            _ => {
                return Err(FmuError::Variable(format!(
                    "{} is not a Real",
                    self.vars[v.index].name
                )))
            }
        })
    }

    /// fmi2GetInteger of one variable.
    pub fn get_integer(&mut self, vr: u32) -> Result<i32, FmuError> {
        let v = self.variable(vr, Type::Integer)?;
        match v.slot {
            Slot::Substeps => Ok(self.values.substeps),
            _ => Err(FmuError::Variable(format!(
                "{} is not an Integer",
                self.vars[v.index].name
            ))),
        }
    }

    /// fmi2GetBoolean of one variable.
    pub fn get_boolean(&mut self, vr: u32) -> Result<bool, FmuError> {
        let v = self.variable(vr, Type::Boolean)?;
        match v.slot {
            Slot::IgnoreLimits => Ok(self.values.ignore_limits),
            Slot::Done | Slot::Success => match self.built()? {
                Sim::Loop(l) => Ok(match (&l.ended, v.slot) {
                    (None, _) => false,
                    (Some(_), Slot::Done) => true,
                    (Some((success, _)), _) => *success,
                }),
                Sim::Plant(_) => Ok(false),
            },
            _ => Err(FmuError::Variable(format!(
                "{} is not a Boolean",
                self.vars[v.index].name
            ))),
        }
    }

    /// fmi2GetString of one variable.
    pub fn get_string(&mut self, vr: u32) -> Result<&str, FmuError> {
        let v = self.variable(vr, Type::String)?;
        match v.slot {
            Slot::Path => Ok(description::name_of(
                description::PATH_KINDS,
                self.values.path,
            )),
            Slot::TrackPolicy => Ok(description::name_of(
                description::TRACK_POLICIES,
                self.values.track_policy,
            )),
            _ => Err(FmuError::Variable(format!(
                "{} is not a String",
                self.vars[v.index].name
            ))),
        }
    }

    fn state(&mut self) -> Result<ChainState, FmuError> {
        Ok(match self.built()? {
            Sim::Plant(p) => p.state,
            Sim::Loop(l) => *l.run.state(),
        })
    }

    /// The plant's parameters of the values (the plant's own rules validate them).
    fn plant_params(&self) -> Result<wmra_plant::Params, FmuError> {
        let v = &self.values;
        let substeps = u32::try_from(v.substeps).map_err(|_| {
            FmuError::Value(format!("substeps = {}: must be in 1..=1000", v.substeps))
        })?;
        let mut p = wmra_plant::Params {
            dt: v.dt,
            substeps,
            ..wmra_plant::Params::default()
        };
        if self.kind == Kind::Plant {
            p.initial_q = Some(v.q0[..self.chain.dof()].to_vec());
        }
        p.validate(&self.chain).map_err(|e| {
            FmuError::Value(match self.kind {
                Kind::Plant => format!("parameters (q0.*, dt, substeps): {e}"),
                Kind::ClosedLoop => format!("parameters (dt, substeps): {e}"),
            })
        })?;
        Ok(p)
    }

    /// The run options of the closed loop's values, as `wmra run --fused` builds them.
    pub fn run_options(&self) -> Result<RunOptions, FmuError> {
        let v = &self.values;
        let mut o = RunOptions::new(v.goal);
        o.model = self.chain.clone();
        o.plant = self.plant_params()?;
        if v.duration < 0.0 {
            return Err(FmuError::Value(format!(
                "duration = {}: must be >= 0 (0: the shortest within the velocity limits)",
                v.duration
            )));
        }
        o.duration = (v.duration > 0.0).then_some(v.duration);
        let fixed = v.track_policy == v1::TrackPolicy::Fixed;
        o.goal_options = v1::GoalOptions {
            ignore_limits: v.ignore_limits,
            track_policy: v.track_policy as i32,
            track_position: fixed.then_some(v.track),
            path: v.path as i32,
            rail_position: (fixed && self.chain.rail().is_some()).then_some(v.rail),
        };
        o.run_id = "fmu".to_string();
        Ok(o)
    }

    /// The simulation of the current parameters (built once per change).
    fn built(&mut self) -> Result<&Sim, FmuError> {
        if self.sim.is_none() {
            let sim = match self.kind {
                Kind::Plant => {
                    let p = self.plant_params()?;
                    Sim::Plant(PlantSim {
                        stops: p.end_stops(),
                        substeps: p.substeps,
                        state: p.initial_state(&self.chain),
                    })
                }
                Kind::ClosedLoop => {
                    let opts = self.run_options()?;
                    let mut run = Loop::new(&opts).map_err(|e| FmuError::Value(e.to_string()))?;
                    let ended = match run
                        .answer(&mut |_| Ok(()))
                        .map_err(|e| FmuError::Run(e.to_string()))?
                    {
                        Turn::Answered => None,
                        Turn::Ended(o) => Some(ended(&o, &mut self.log)),
                    };
                    Sim::Loop(LoopSim {
                        run: Box::new(run),
                        ended,
                    })
                }
            };
            self.sim = Some(sim);
        }
        self.sim
            .as_ref()
            .ok_or_else(|| FmuError::State("the simulation was not built".into()))
    }

    /// How many control periods `h` is (a whole number of them, at least one).
    pub fn periods(&self, h: f64) -> Result<u64, FmuError> {
        let dt = self.values.dt;
        let n = (h / dt).round();
        if !(h.is_finite() && h > 0.0) || n < 1.0 || (n * dt - h).abs() > 1e-6 * dt {
            return Err(FmuError::Step(format!(
                "communicationStepSize = {h} s: must be a whole multiple of dt = {dt} s \
                 (within 1e-6 dt)"
            )));
        }
        if n > 1e12 {
            return Err(FmuError::Step(format!(
                "communicationStepSize = {h} s: more than 10^12 control periods of {dt} s"
            )));
        }
        Ok(n as u64)
    }

    /// fmi2DoStep from `t` over `h`: `h / dt` control periods. The closed loop holds its
    /// last state once its run has ended (`done`).
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), FmuError> {
        self.expect(&[Phase::Stepping], "fmi2DoStep")?;
        let now = self.time();
        if (t - now).abs() > 1e-6 * self.values.dt {
            return Err(FmuError::Step(format!(
                "currentCommunicationPoint = {t} s: the unit is at {now} s \
                 ({} control periods of {} s from {} s)",
                self.steps, self.values.dt, self.start_time
            )));
        }
        let n = self.periods(h)?;
        let dt = self.values.dt;
        let tau = self.values.tau;
        let Some(sim) = self.sim.as_mut() else {
            return Err(FmuError::State("fmi2DoStep before initialisation".into()));
        };
        let result = match sim {
            Sim::Plant(p) => plant_steps(&self.chain, p, &tau, dt, n, self.steps),
            Sim::Loop(l) => loop_steps(l, n, &mut self.log),
        };
        match result {
            Ok(()) => {
                self.steps += n;
                Ok(())
            }
            Err((done, e)) => {
                self.steps += done;
                self.phase = Phase::Failed;
                Err(e)
            }
        }
    }
}

/// `n` plant steps under `tau`; on failure the steps done and the error.
fn plant_steps(
    chain: &Chain,
    p: &mut PlantSim,
    tau: &[f64; 5],
    dt: f64,
    n: u64,
    from: u64,
) -> Result<(), (u64, FmuError)> {
    let tau = Vector5::from(*tau);
    for i in 0..n {
        p.state = plant_step(chain, &p.stops, &p.state, &tau, dt, p.substeps).map_err(|e| {
            (
                i,
                FmuError::Run(format!(
                    "control period {} (from step {from}): {e}",
                    from + i
                )),
            )
        })?;
    }
    Ok(())
}

/// `n` control periods of the closed loop (none once it has ended).
fn loop_steps(
    l: &mut LoopSim,
    n: u64,
    log: &mut Vec<(Level, String)>,
) -> Result<(), (u64, FmuError)> {
    for i in 0..n {
        if l.ended.is_some() {
            return Ok(());
        }
        let run = &mut l.run;
        let fail = |e: wmra_sim::fused::FusedError| (i, FmuError::Run(e.to_string()));
        run.advance().map_err(fail)?;
        if let Turn::Ended(o) = run.answer(&mut |_| Ok(())).map_err(fail)? {
            l.ended = Some(ended(&o, log));
        }
    }
    Ok(())
}

/// The end of the closed loop's run, said to the logger (a warning when the goal was not
/// reached): `(success, reason)`.
fn ended(o: &wmra_plant::Outcome, log: &mut Vec<(Level, String)>) -> (bool, String) {
    let level = if o.success {
        Level::Info
    } else {
        Level::Warning
    };
    log.push((
        level,
        format!(
            "the run ended at step {} (t = {} s): {}",
            o.last_step,
            o.t,
            if o.success {
                "reached"
            } else {
                o.reason.as_str()
            }
        ),
    ));
    (o.success, o.reason.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vr(u: &Unit, name: &str) -> u32 {
        u.variables()
            .iter()
            .position(|v| v.name == name)
            .unwrap_or_else(|| panic!("{name}")) as u32
    }

    #[test]
    fn a_step_that_is_not_a_whole_number_of_periods_is_refused_naming_dt() {
        let mut u = Unit::new(Kind::Plant, Chain::default());
        u.enter_initialization().expect("init");
        u.exit_initialization().expect("exit");
        let e = u.do_step(0.0, 0.0015).expect_err("1.5 dt");
        assert!(
            e.to_string().contains("whole multiple of dt = 0.001"),
            "{e}"
        );
        let e = u.do_step(0.5, 0.001).expect_err("wrong time");
        assert!(e.to_string().contains("currentCommunicationPoint"), "{e}");
        u.do_step(0.0, 0.003).expect("3 dt");
        assert!((u.time() - 0.003).abs() < 1e-15);
    }

    #[test]
    fn bad_values_name_the_variable_and_the_bound() {
        let mut u = Unit::new(Kind::ClosedLoop, Chain::default());
        let e = u.set_real(vr(&u, "goal.x"), f64::NAN).expect_err("NaN");
        assert!(e.to_string().contains("goal.x = NaN"), "{e}");
        let e = u.set_string(vr(&u, "path"), "spline").expect_err("spline");
        assert!(e.to_string().contains("[\"cubic\", \"quintic\"]"), "{e}");
        u.set_real(vr(&u, "dt"), 0.5).expect("set");
        u.enter_initialization().expect("init");
        let e = u.exit_initialization().expect_err("dt 0.5");
        assert!(e.to_string().contains("dt"), "{e}");
        let e = u.get_integer(vr(&u, "q.theta1")).expect_err("type");
        assert!(e.to_string().contains("not a Integer"), "{e}");
        let e = u.get_real(999).expect_err("vr");
        assert!(e.to_string().contains("value reference 999"), "{e}");
    }

    #[test]
    fn a_parameter_is_fixed_once_stepping() {
        let mut u = Unit::new(Kind::Plant, Chain::default());
        u.enter_initialization().expect("init");
        u.exit_initialization().expect("exit");
        let e = u.set_real(vr(&u, "dt"), 0.002).expect_err("fixed");
        assert!(e.to_string().contains("fixed parameter"), "{e}");
        u.set_real(vr(&u, "tau.theta1"), 0.1).expect("an input");
    }

    #[test]
    fn a_snapshot_restores_the_same_trajectory_bit_for_bit() {
        let mut u = Unit::new(Kind::ClosedLoop, Chain::default());
        u.enter_initialization().expect("init");
        u.exit_initialization().expect("exit");
        u.do_step(0.0, 0.2).expect("step");
        let s = u.snapshot();
        let q = vr(&u, "q.theta2");
        let run = |u: &mut Unit| -> Vec<u64> {
            (0..50)
                .map(|_| {
                    let t = u.time();
                    u.do_step(t, 0.01).expect("step");
                    u.get_real(q).expect("q").to_bits()
                })
                .collect()
        };
        let first = run(&mut u);
        u.restore(&s).expect("restore");
        assert!((u.time() - 0.2).abs() < 1e-12);
        assert_eq!(first, run(&mut u));
    }
}
