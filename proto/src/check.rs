//! Field checks applied on receipt: every refusal names the field and the bound.

use crate::v1;
use nalgebra::Vector5;

/// A field of a received message is out of bounds.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {problem}")]
pub struct FieldError {
    /// Dotted field path, e.g. `TorqueCommand.tau[2]`.
    pub field: String,
    /// What is wrong, with the bound, e.g. `has 3 entries, expected 4`.
    pub problem: String,
}

impl FieldError {
    /// A new error.
    pub fn new(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            problem: problem.into(),
        }
    }
}

/// The joint coordinates of a model with `dof` coordinates, for messages.
pub fn joint_list(dof: usize) -> &'static str {
    if dof == 5 {
        "[theta1, theta2, theta3, s, z_b]"
    } else {
        "[theta1, theta2, theta3, y_b]"
    }
}

/// A model's DOF count as the wire states it: 4 (`[theta1, theta2, theta3, y_b or s]`) or 5
/// (with the rail, `[theta1, theta2, theta3, s, z_b]`).
pub fn dof(field: &str, dof: usize) -> Result<usize, FieldError> {
    if dof == 4 || dof == 5 {
        Ok(dof)
    } else {
        Err(FieldError::new(
            field,
            format!("is {dof}, must be 4 (no rail) or 5 (with the rail)"),
        ))
    }
}

/// A joint vector of a model with `dof` (4 or 5) coordinates: exactly `dof` finite entries,
/// returned in the first `dof` slots of a 5-vector (slot 4 is 0 at 4 DOF).
pub fn joints(field: &str, v: &[f64], dof: usize) -> Result<Vector5<f64>, FieldError> {
    if v.len() != dof {
        return Err(FieldError::new(
            field,
            format!(
                "has {} entries, expected {dof} {}",
                v.len(),
                joint_list(dof)
            ),
        ));
    }
    let mut out = Vector5::zeros();
    for (i, x) in v.iter().enumerate() {
        out[i] = finite_at(|| format!("{field}[{i}]"), *x)?;
    }
    Ok(out)
}

/// A finite number.
pub fn finite(field: &str, x: f64) -> Result<f64, FieldError> {
    finite_at(|| field.to_string(), x)
}

/// A finite number, the field's name built only for a refusal (these checks run on every
/// message of the control path).
fn finite_at(field: impl FnOnce() -> String, x: f64) -> Result<f64, FieldError> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(FieldError::new(field(), format!("is {x}, must be finite")))
    }
}

/// A present, finite 3-vector.
pub fn vec3(field: &str, v: Option<&v1::Vec3>) -> Result<[f64; 3], FieldError> {
    let v = v.ok_or_else(|| FieldError::new(field, "is missing"))?;
    Ok([
        finite_at(|| format!("{field}.x"), v.x)?,
        finite_at(|| format!("{field}.y"), v.y)?,
        finite_at(|| format!("{field}.z"), v.z)?,
    ])
}

/// A 3-vector message.
pub fn to_vec3(v: [f64; 3]) -> v1::Vec3 {
    v1::Vec3 {
        x: v[0],
        y: v[1],
        z: v[2],
    }
}

/// The longest goal duration, s: a goal's motion lasts `(0, MAX_GOAL_DURATION]`.
pub const MAX_GOAL_DURATION: f64 = 3600.0;

/// Whether `d` is a goal duration a Goal may carry: finite and in `(0, MAX_GOAL_DURATION]`
/// (the one bound of `Goal.duration`, `wmra run --duration` and a sweep's `duration`).
pub fn goal_duration_ok(d: f64) -> bool {
    d.is_finite() && d > 0.0 && d <= MAX_GOAL_DURATION
}

/// Check a goal's own fields (not its reachability, which is the planner's job).
pub fn goal(g: &v1::Goal) -> Result<[f64; 3], FieldError> {
    if g.id == 0 {
        return Err(FieldError::new("Goal.id", "is 0, must be non-zero"));
    }
    let target = vec3("Goal.target", g.target.as_ref())?;
    if let Some(d) = g.duration {
        let d = finite("Goal.duration", d)?;
        if !goal_duration_ok(d) {
            return Err(FieldError::new(
                "Goal.duration",
                format!("is {d} s, must be in (0, {MAX_GOAL_DURATION}]"),
            ));
        }
    }
    if let Some(t) = g.start_time {
        let t = finite("Goal.start_time", t)?;
        if t < 0.0 {
            return Err(FieldError::new(
                "Goal.start_time",
                format!("is {t} s, must be >= 0"),
            ));
        }
    }
    for (i, v) in g.via.iter().enumerate() {
        vec3(&format!("Goal.via[{i}]"), Some(v))?;
    }
    if g.via.len() > 64 {
        return Err(FieldError::new(
            "Goal.via",
            format!("has {} points, at most 64", g.via.len()),
        ));
    }
    if let Some(opts) = &g.options {
        if let Some(y) = opts.track_position {
            finite("Goal.options.track_position", y)?;
        }
        if let Some(z) = opts.rail_position {
            finite("Goal.options.rail_position", z)?;
        }
        if v1::TrackPolicy::try_from(opts.track_policy).is_err() {
            return Err(FieldError::new(
                "Goal.options.track_policy",
                format!(
                    "is {}, must be 0 (nearest), 1 (fixed) or 2 (manipulability)",
                    opts.track_policy
                ),
            ));
        }
        if v1::PathKind::try_from(opts.path).is_err() {
            return Err(FieldError::new(
                "Goal.options.path",
                format!("is {}, must be 0 (cubic) or 1 (quintic)", opts.path),
            ));
        }
    }
    Ok(target)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_vectors_are_checked() {
        assert!(joints("q", &[0.0; 4], 4).is_ok());
        let e = joints("q", &[0.0; 3], 4).expect_err("short");
        assert!(e.to_string().contains("3 entries"), "{e}");
        let e = joints("q", &[0.0, f64::NAN, 0.0, 0.0], 4).expect_err("nan");
        assert_eq!(e.field, "q[1]");
        // The rail's fifth coordinate: 5 entries at 5 DOF, never at 4 (and the reverse).
        let q = joints("q", &[0.1, 0.2, 0.3, 0.4, 0.5], 5).expect("5 DOF");
        assert_eq!(q[4], 0.5);
        let e = joints("q", &[0.0; 5], 4).expect_err("5 at 4 DOF");
        assert!(e.problem.contains("expected 4"), "{e}");
        let e = joints("q", &[0.0; 4], 5).expect_err("4 at 5 DOF");
        assert!(
            e.problem
                .contains("expected 5 [theta1, theta2, theta3, s, z_b]"),
            "{e}"
        );
        assert_eq!(joints("q", &[1.0; 4], 4).expect("4 DOF")[4], 0.0);
        assert!(dof("dof", 3).is_err() && dof("dof", 6).is_err());
        assert_eq!(dof("dof", 5), Ok(5));
    }

    #[test]
    fn goals_are_checked() {
        let mut g = v1::Goal {
            id: 1,
            target: Some(to_vec3([0.2, 0.1, 0.2])),
            ..Default::default()
        };
        assert!(goal(&g).is_ok());
        g.duration = Some(-1.0);
        assert_eq!(goal(&g).expect_err("neg").field, "Goal.duration");
        g.duration = None;
        g.target = None;
        assert_eq!(goal(&g).expect_err("missing").field, "Goal.target");
        g.target = Some(to_vec3([f64::INFINITY, 0.0, 0.0]));
        assert_eq!(goal(&g).expect_err("inf").field, "Goal.target.x");
        g.target = Some(to_vec3([0.2, 0.1, 0.2]));
        g.id = 0;
        assert_eq!(goal(&g).expect_err("id").field, "Goal.id");
    }
}
