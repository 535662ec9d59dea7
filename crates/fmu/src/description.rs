//! The two units' variables — one table per unit and model, what `modelDescription.xml`
//! declares and what the binary serves by value reference — and the XML itself.

use std::fmt::Write as _;

use wmra_model::chain::Chain;
use wmra_proto::v1;

use crate::unit::FmuError;

/// The FMI version of the units.
pub const FMI_VERSION: &str = "2.0";

/// The two co-simulation units.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// The plant alone: torques in, `q`, `q'` and the tool out (the plant's step, RK4 with
    /// end stops).
    Plant,
    /// The whole co-simulation of one goal (planner, dynamics, plant): the goal in as
    /// parameters, `q`, `q'`, `tau`, the tool, `done` and `success` out.
    ClosedLoop,
}

impl Kind {
    /// Both.
    pub const ALL: [Kind; 2] = [Kind::Plant, Kind::ClosedLoop];

    /// The FMU's `modelIdentifier` (its binary's and its file's name).
    pub fn identifier(self) -> &'static str {
        match self {
            Kind::Plant => "wmra_plant",
            Kind::ClosedLoop => "wmra_closed_loop",
        }
    }

    /// The unit whose `modelIdentifier` is `id`.
    pub fn from_identifier(id: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.identifier() == id)
    }

    fn description(self) -> &'static str {
        match self {
            Kind::Plant => {
                "wmra plant: the wheelchair-mounted arm on its track (RK4 with end stops); \
                 joint torques and track forces in, joint positions, velocities and the tool out"
            }
            Kind::ClosedLoop => {
                "wmra closed loop: one goal planned, tracked and integrated by wmra's planner, \
                 dynamics service and plant (the record of `wmra run --fused`)"
            }
        }
    }
}

/// An FMI base type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Type {
    /// fmi2Real.
    Real,
    /// fmi2Integer.
    Integer,
    /// fmi2Boolean.
    Boolean,
    /// fmi2String.
    String,
}

impl Type {
    fn element(self) -> &'static str {
        match self {
            Type::Real => "Real",
            Type::Integer => "Integer",
            Type::Boolean => "Boolean",
            Type::String => "String",
        }
    }
}

/// Where a variable lives in a unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    /// Initial position of coordinate i (plant).
    Q0(usize),
    /// Control period, s.
    Dt,
    /// RK4 sub-steps per control period.
    Substeps,
    /// Torque or force on coordinate i (the plant's input; the closed loop's output).
    Tau(usize),
    /// Position of coordinate i.
    Q(usize),
    /// Velocity of coordinate i.
    Qd(usize),
    /// Tool position, axis i of frame 0.
    Tool(usize),
    /// Goal, axis i of frame 0 (closed loop).
    Goal(usize),
    /// Motion duration, s (0: the shortest within the velocity limits).
    Duration,
    /// `cubic` or `quintic`.
    Path,
    /// `nearest`, `fixed` or `manipulability`.
    TrackPolicy,
    /// Track position for `fixed`, m.
    Track,
    /// Rail position for `fixed`, m.
    Rail,
    /// Solve and run without joint and track limits.
    IgnoreLimits,
    /// The run has ended.
    Done,
    /// It ended as asked.
    Success,
}

/// A variable's causality.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// Set before initialisation, fixed after.
    Parameter,
    /// Set before each step.
    Input,
    /// Computed.
    Output,
}

impl Causality {
    fn attribute(self) -> &'static str {
        match self {
            Causality::Parameter => "parameter",
            Causality::Input => "input",
            Causality::Output => "output",
        }
    }
}

/// One scalar variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// Its name (structured: `q.theta1`).
    pub name: String,
    /// What it is.
    pub slot: Slot,
    /// Its type.
    pub ty: Type,
    /// Parameter, input or output.
    pub causality: Causality,
    /// Start value of a parameter or an input, as the XML writes it.
    pub start: Option<String>,
    /// Unit (SI).
    pub unit: Option<&'static str>,
    /// What it means.
    pub description: String,
}

/// The defaults a unit's parameters start from (those of `wmra run`).
#[derive(Debug, Clone, PartialEq)]
pub struct Defaults {
    /// The plant's initial q (its home pose on this chain).
    pub q0: [f64; 5],
    /// Control period, s.
    pub dt: f64,
    /// RK4 sub-steps.
    pub substeps: u32,
    /// The closed loop's goal, m.
    pub goal: [f64; 3],
    /// Its duration, s.
    pub duration: f64,
}

impl Defaults {
    /// The plant's defaults on `chain`, and the README's goal.
    pub fn of(chain: &Chain) -> Self {
        let p = wmra_plant::Params::default();
        let q = p.initial_q(chain);
        Self {
            q0: [q[0], q[1], q[2], q[3], q[4]],
            dt: p.dt,
            substeps: p.substeps,
            goal: DEFAULT_GOAL,
            duration: 2.0,
        }
    }
}

/// The closed loop's `path` values (the first is the default).
pub const PATH_KINDS: &[(&str, v1::PathKind)] = &[
    ("cubic", v1::PathKind::Cubic),
    ("quintic", v1::PathKind::Quintic),
];

/// The closed loop's `track_policy` values (the first is the default).
pub const TRACK_POLICIES: &[(&str, v1::TrackPolicy)] = &[
    ("nearest", v1::TrackPolicy::Nearest),
    ("fixed", v1::TrackPolicy::Fixed),
    ("manipulability", v1::TrackPolicy::Manipulability),
];

/// The value `text` names in `table`, or an error naming the variable and the choices.
pub fn choice<T: Copy>(variable: &str, table: &[(&str, T)], text: &str) -> Result<T, FmuError> {
    table
        .iter()
        .find(|(n, _)| *n == text)
        .map(|(_, v)| *v)
        .ok_or_else(|| {
            let names: Vec<&str> = table.iter().map(|(n, _)| *n).collect();
            FmuError::Value(format!("{variable} = {text:?}: must be one of {names:?}"))
        })
}

/// The name of `value` in `table`.
pub fn name_of<T: Copy + PartialEq>(table: &[(&'static str, T)], value: T) -> &'static str {
    table
        .iter()
        .find(|(_, v)| *v == value)
        .map_or("", |(n, _)| n)
}

/// The closed loop's default goal (the README's first run), m.
pub const DEFAULT_GOAL: [f64; 3] = [0.20, 0.30, 0.25];

const AXES: [&str; 3] = ["x", "y", "z"];

/// A real as the XML writes it (shortest text that reads back to the same f64).
fn real(v: f64) -> String {
    format!("{v:?}")
}

/// A variable of type `ty`.
fn var(
    name: impl Into<String>,
    slot: Slot,
    ty: Type,
    causality: Causality,
    start: Option<String>,
    unit: Option<&'static str>,
    description: impl Into<String>,
) -> Variable {
    Variable {
        name: name.into(),
        slot,
        ty,
        causality,
        start,
        unit,
        description: description.into(),
    }
}

/// The unit of a per-coordinate slot: a position, velocity or generalised force of a
/// revolute joint (the first three) or a prismatic one (the track, the rail).
fn unit_of(slot: Slot) -> &'static str {
    let (i, kind) = match slot {
        Slot::Q0(i) | Slot::Q(i) => (i, 0),
        Slot::Qd(i) => (i, 1),
        Slot::Tau(i) => (i, 2),
        _ => return "1",
    };
    let revolute = ["rad", "rad/s", "N.m"];
    let prismatic = ["m", "m/s", "N"];
    if i < 3 {
        revolute[kind]
    } else {
        prismatic[kind]
    }
}

/// One Real per coordinate: `prefix.<joint>`, in slot `slot(i)`.
fn per_joint(
    v: &mut Vec<Variable>,
    joints: &[&str],
    prefix: &str,
    slot: fn(usize) -> Slot,
    causality: Causality,
    start: impl Fn(usize) -> Option<f64>,
    what: impl Fn(&str) -> String,
) {
    for (i, j) in joints.iter().enumerate() {
        v.push(var(
            format!("{prefix}.{j}"),
            slot(i),
            Type::Real,
            causality,
            start(i).map(real),
            Some(unit_of(slot(i))),
            what(j),
        ));
    }
}

/// One Real per axis of frame 0: `prefix.x`, `.y`, `.z`.
fn per_axis(
    v: &mut Vec<Variable>,
    prefix: &str,
    slot: fn(usize) -> Slot,
    causality: Causality,
    start: Option<[f64; 3]>,
    what: &str,
) {
    for (i, a) in AXES.iter().enumerate() {
        v.push(var(
            format!("{prefix}.{a}"),
            slot(i),
            Type::Real,
            causality,
            start.map(|s| real(s[i])),
            Some("m"),
            format!("{what}, {a} in frame 0"),
        ));
    }
}

/// The variables of `kind` on `chain`, in value-reference order (value reference = index).
pub fn variables(kind: Kind, chain: &Chain, d: &Defaults) -> Vec<Variable> {
    use Causality::{Input, Output, Parameter};
    let joints = chain.joint_names();
    let none = |_| None;
    let mut v = Vec::new();
    match kind {
        Kind::Plant => per_joint(
            &mut v,
            joints,
            "q0",
            Slot::Q0,
            Parameter,
            |i| Some(d.q0[i]),
            |j| format!("initial {j} (at rest)"),
        ),
        Kind::ClosedLoop => {
            per_axis(
                &mut v,
                "goal",
                Slot::Goal,
                Parameter,
                Some(d.goal),
                "tool goal",
            );
            let fixed = |name: &str, slot, ty, start: String, unit, what: &str| {
                var(name, slot, ty, Parameter, Some(start), unit, what)
            };
            v.extend([
                fixed(
                    "duration",
                    Slot::Duration,
                    Type::Real,
                    real(d.duration),
                    Some("s"),
                    "motion duration (0: the shortest within the velocity limits)",
                ),
                fixed(
                    "path",
                    Slot::Path,
                    Type::String,
                    PATH_KINDS[0].0.into(),
                    None,
                    "joint path kind: cubic (the paper's) or quintic",
                ),
                fixed(
                    "track_policy",
                    Slot::TrackPolicy,
                    Type::String,
                    TRACK_POLICIES[0].0.into(),
                    None,
                    "how the track position is chosen: nearest, fixed (track, rail) or \
                     manipulability",
                ),
                fixed(
                    "track",
                    Slot::Track,
                    Type::Real,
                    real(0.0),
                    Some("m"),
                    "track position (y_b or arc length s) for track_policy = fixed",
                ),
                fixed(
                    "rail",
                    Slot::Rail,
                    Type::Real,
                    real(0.0),
                    Some("m"),
                    "rail position z_b for track_policy = fixed (a model with a rail)",
                ),
                fixed(
                    "ignore_limits",
                    Slot::IgnoreLimits,
                    Type::Boolean,
                    "false".into(),
                    None,
                    "solve and run without joint and track limits (the paper's example)",
                ),
            ]);
        }
    }
    v.push(var(
        "dt",
        Slot::Dt,
        Type::Real,
        Parameter,
        Some(real(d.dt)),
        Some("s"),
        "control period: every communication step is a multiple of it",
    ));
    v.push(var(
        "substeps",
        Slot::Substeps,
        Type::Integer,
        Parameter,
        Some(d.substeps.to_string()),
        None,
        "RK4 sub-steps per control period",
    ));
    if kind == Kind::Plant {
        per_joint(
            &mut v,
            joints,
            "tau",
            Slot::Tau,
            Input,
            |_| Some(0.0),
            |j| format!("torque or force on {j}, held over the step"),
        );
    }
    per_joint(&mut v, joints, "q", Slot::Q, Output, none, |j| {
        format!("position of {j}")
    });
    per_joint(&mut v, joints, "qd", Slot::Qd, Output, none, |j| {
        format!("velocity of {j}")
    });
    if kind == Kind::ClosedLoop {
        per_joint(&mut v, joints, "tau", Slot::Tau, Output, none, |j| {
            format!("the dynamics service's command on {j} for the step from now")
        });
    }
    per_axis(&mut v, "tool", Slot::Tool, Output, None, "tool position");
    if kind == Kind::ClosedLoop {
        let flag =
            |name: &str, slot, what: &str| var(name, slot, Type::Boolean, Output, None, None, what);
        v.push(flag(
            "done",
            Slot::Done,
            "the run has ended (the arm holds from here)",
        ));
        v.push(flag(
            "success",
            Slot::Success,
            "the run ended as asked (goal reached, at rest)",
        ));
    }
    v
}

/// FNV-1a, 64 bits: the GUID's hash (stable across builds and platforms).
fn fnv1a(parts: &[&[u8]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in parts {
        for b in *p {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        h ^= 0xff;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The GUID of `kind` on the model file text `model_text`: names the unit and hashes it with
/// the model and this build's version, so a binary refuses resources that are not its own.
pub fn guid(kind: Kind, model_text: &str) -> String {
    let h = fnv1a(&[
        kind.identifier().as_bytes(),
        model_text.as_bytes(),
        env!("CARGO_PKG_VERSION").as_bytes(),
    ]);
    format!("{{{}-{h:016x}}}", kind.identifier())
}

/// The unit a GUID names (its prefix), if any.
pub fn kind_of_guid(guid: &str) -> Option<Kind> {
    let inner = guid.strip_prefix('{')?.strip_suffix('}')?;
    let (id, _) = inner.rsplit_once('-')?;
    Kind::from_identifier(id)
}

fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c => o.push(c),
        }
    }
    o
}

/// `modelDescription.xml` of `kind` on `chain` (read from `model_text`).
pub fn model_description(kind: Kind, chain: &Chain, model_text: &str) -> String {
    let d = Defaults::of(chain);
    let vars = variables(kind, chain, &d);
    let id = kind.identifier();
    let mut x = String::new();
    // Writing to a String cannot fail.
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="{FMI_VERSION}" modelName="{id}" guid="{}" description="{}" author="wmra" version="{}" generationTool="wmra {}" variableNamingConvention="structured" numberOfEventIndicators="0">"#,
        escape(&guid(kind, model_text)),
        escape(kind.description()),
        env!("CARGO_PKG_VERSION"),
        env!("CARGO_PKG_VERSION"),
    );
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{id}" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>"#
    );
    let mut used: Vec<&str> = vars.iter().filter_map(|v| v.unit).collect();
    used.sort_unstable();
    used.dedup();
    let _ = writeln!(x, "  <UnitDefinitions>");
    for u in used {
        let _ = writeln!(x, r#"    <Unit name="{}"/>"#, escape(u));
    }
    let _ = writeln!(x, "  </UnitDefinitions>");
    let stop = match kind {
        Kind::Plant => 1.0,
        Kind::ClosedLoop => d.duration + 1.0,
    };
    let _ = writeln!(
        x,
        r#"  <DefaultExperiment startTime="0.0" stopTime="{}" stepSize="{}"/>"#,
        real(stop),
        real(d.dt)
    );
    let _ = writeln!(x, "  <ModelVariables>");
    for (vr, v) in vars.iter().enumerate() {
        let variability = match (v.causality, v.ty) {
            (Causality::Parameter, _) => "fixed",
            (_, Type::Real) => "continuous",
            _ => "discrete",
        };
        let _ = writeln!(x, r#"    <!-- index {} -->"#, vr + 1);
        let _ = writeln!(
            x,
            r#"    <ScalarVariable name="{}" valueReference="{vr}" description="{}" causality="{}" variability="{variability}">"#,
            escape(&v.name),
            escape(&v.description),
            v.causality.attribute(),
        );
        let mut attrs = String::new();
        if let Some(s) = &v.start {
            let _ = write!(attrs, r#" start="{}""#, escape(s));
        }
        if let Some(u) = v.unit {
            let _ = write!(attrs, r#" unit="{}""#, escape(u));
        }
        let _ = writeln!(x, "      <{}{attrs}/>", v.ty.element());
        let _ = writeln!(x, "    </ScalarVariable>");
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    let outputs: Vec<usize> = vars
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output)
        .map(|(i, _)| i + 1)
        .collect();
    let _ = writeln!(x, "    <Outputs>");
    for i in &outputs {
        let _ = writeln!(x, r#"      <Unknown index="{i}"/>"#);
    }
    let _ = writeln!(x, "    </Outputs>");
    let _ = writeln!(x, "    <InitialUnknowns>");
    for i in &outputs {
        let _ = writeln!(x, r#"      <Unknown index="{i}"/>"#);
    }
    let _ = writeln!(x, "    </InitialUnknowns>");
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_references_are_indices_and_names_are_unique() {
        for chain in [Chain::default()] {
            for kind in Kind::ALL {
                let vars = variables(kind, &chain, &Defaults::of(&chain));
                let mut names: Vec<&str> = vars.iter().map(|v| v.name.as_str()).collect();
                names.sort_unstable();
                let n = names.len();
                names.dedup();
                assert_eq!(names.len(), n, "{kind:?}: a name twice");
                let xml = model_description(kind, &chain, "");
                assert!(xml.contains(&format!("modelIdentifier=\"{}\"", kind.identifier())));
                assert_eq!(kind_of_guid(&guid(kind, "")), Some(kind));
            }
        }
    }

    #[test]
    fn the_guid_changes_with_the_model_and_names_the_unit() {
        assert_ne!(guid(Kind::Plant, ""), guid(Kind::Plant, "[track]"));
        assert_ne!(guid(Kind::Plant, ""), guid(Kind::ClosedLoop, ""));
        assert_eq!(kind_of_guid("{nothing-0123}"), None);
        assert_eq!(kind_of_guid("wmra_plant-0123"), None);
    }
}
