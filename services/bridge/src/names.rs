//! The names of a wmra recording in Rerun: the entity paths ([`paths`]) and the two
//! timelines ([`SIM_TIME`], [`STEP`]). Every module that logs or lays out data takes its names
//! from here: [`crate::telemetry`] (per step), [`crate::scene`] (static), [`crate::blueprint`]
//! (the layout), and the tests that read a recording back.

/// Stable entity paths. Everything 3D lives under `world` (= frame 0, z up, metres).
pub mod paths {
    /// Frame 0 of the model: the wheelchair's frame, z up, the straight track along +y.
    pub const WORLD: &str = "world";
    /// Frame-0 axes (x red, y green, z blue), static.
    pub const FRAME0: &str = "world/frame0";
    /// The track, static: on the straight track a line strip along y from y_b min to
    /// max; on any other track one strip through all its pieces (lines and arcs, sampled) at
    /// the track's height, z = 0.
    pub const TRACK: &str = "world/track";
    /// The wheelchair (children `seat`, `backrest`, `armrest`, `wheels`, `casters`), static.
    pub const WHEELCHAIR: &str = "world/wheelchair";
    /// Parent of the workspace point sets `world/workspace/<name>`, static.
    pub const WORKSPACE: &str = "world/workspace";
    /// Link frames, each a `Transform3D` (pose in frame 0) per logged step, with its static
    /// geometry in the child `<frame>/geometry`: frame B, frame 1, frame 2, frame 3, tool.
    /// Frame B rides the track and, with the rail, the rail at `z_b`: its geometry is the
    /// carriage without a rail, the slider ([`SLIDER`]) with one.
    pub const FRAMES: [&str; 5] = [
        "world/arm/carriage",
        "world/arm/turntable",
        "world/arm/upper_arm",
        "world/arm/forearm",
        "world/arm/tool",
    ];
    /// With a rail only: frame C, the carriage on the track at `s` (z = 0, turned with the
    /// track), a `Transform3D` per logged step, with its static children `rail/geometry` (the
    /// rail: a vertical line over the range of `z_b`) and `rail/carriage` (the carriage block).
    pub const RAIL: &str = "world/arm/rail";
    /// With a rail only: the slider, static in frame B (it rides the rail at `z_b` and
    /// carries the arm's base).
    pub const SLIDER: &str = "world/arm/carriage/slider";
    /// The tool's trail: the logged tool positions as line strips, `world/tool_trail/tail`
    /// (the latest, re-logged every logged step) and the completed segments
    /// `world/tool_trail/s00000`, `s00001`, ... (each logged once, when complete).
    pub const TRAIL: &str = "world/tool_trail";
    /// Goal targets: Points3D with a label per goal, logged when the plan result arrives.
    pub const GOAL: &str = "world/goal";
    /// The goals' labels, a little above each goal (at the goal they would cover the tool
    /// that reaches it).
    pub const GOAL_LABELS: &str = "world/goal/labels";
    /// The accepted path in Cartesian space (the paper's Fig. 7), logged at its start step.
    pub const PLAN_PATH: &str = "world/plan/path";
    /// The paper's Fig. 8-10: the planned path and the tool's path projected on the planes
    /// of frame 0, `projections/<xy|xz|yz>/{plan,goal,axes}` and `.../tool/<segment>` (2D, m;
    /// each plane's first axis to the right, its second up).
    pub const PROJECTIONS: &str = "projections";
    /// The three planes of [`PROJECTIONS`], with the frame-0 axes (0 = x, 1 = y, 2 = z) each
    /// shows to the right and up.
    pub const PLANES: [(&str, [usize; 2]); 3] = [("xy", [0, 1]), ("xz", [0, 2]), ("yz", [1, 2])];
    /// Joint positions `plots/q/<joint>` (the model's joint names: `theta1`, `theta2`,
    /// `theta3`, `y_b` on the straight track, else `s`, and `z_b` with the rail);
    /// references `plots/q_ref/<joint>`.
    pub const Q: &str = "plots/q";
    /// Reference positions (TorqueCommand.q_ref).
    pub const Q_REF: &str = "plots/q_ref";
    /// Joint velocities.
    pub const QD: &str = "plots/qd";
    /// Reference velocities (TorqueCommand.qd_ref).
    pub const QD_REF: &str = "plots/qd_ref";
    /// Commanded torques `plots/tau/<tau1|tau2|tau3|F4|F5>` ([`tau_names`]).
    pub const TAU: &str = "plots/tau";
    /// Feed-forward part.
    pub const TAU_FF: &str = "plots/tau_ff";
    /// Feedback part.
    pub const TAU_FB: &str = "plots/tau_fb";
    /// Tracking error `q_ref - q` per joint, and `plots/error/tool` (|FK(q_ref) - tool|, m).
    pub const ERROR: &str = "plots/error";
    /// Events as text logs, `events/<source service>`; clock changes on `events/clock`.
    pub const EVENTS: &str = "events";
    /// Names of the torque entries of the 4-DOF model, in Theta order.
    pub const TAU_NAMES: [&str; 4] = ["tau1", "tau2", "tau3", "F4"];
    /// Names of the torque entries with the rail: F5 is the rail's force on `z_b`.
    pub const TAU_NAMES_RAIL: [&str; 5] = ["tau1", "tau2", "tau3", "F4", "F5"];

    /// Names of the torque entries of a model with `dof` coordinates (4 or 5).
    pub fn tau_names(dof: usize) -> &'static [&'static str] {
        if dof >= 5 {
            &TAU_NAMES_RAIL
        } else {
            &TAU_NAMES
        }
    }
}

/// The timeline of sim time (a duration, seconds).
pub const SIM_TIME: &str = "sim_time";
/// The timeline of plant steps (a sequence).
pub const STEP: &str = "step";
