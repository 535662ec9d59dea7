//! Field checks applied on receipt: every refusal names the field and the bound.

use crate::v1;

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

/// A joint vector: exactly 4 finite entries, `[theta1, theta2, theta3, y_b]`.
pub fn joints(field: &str, v: &[f64]) -> Result<[f64; 4], FieldError> {
    if v.len() != 4 {
        return Err(FieldError::new(
            field,
            format!(
                "has {} entries, expected 4 [theta1, theta2, theta3, y_b]",
                v.len()
            ),
        ));
    }
    let mut out = [0.0; 4];
    for (i, (o, x)) in out.iter_mut().zip(v).enumerate() {
        *o = finite(&format!("{field}[{i}]"), *x)?;
    }
    Ok(out)
}

/// A finite number.
pub fn finite(field: &str, x: f64) -> Result<f64, FieldError> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(FieldError::new(field, format!("is {x}, must be finite")))
    }
}

/// A present, finite 3-vector.
pub fn vec3(field: &str, v: Option<&v1::Vec3>) -> Result<[f64; 3], FieldError> {
    let v = v.ok_or_else(|| FieldError::new(field, "is missing"))?;
    Ok([
        finite(&format!("{field}.x"), v.x)?,
        finite(&format!("{field}.y"), v.y)?,
        finite(&format!("{field}.z"), v.z)?,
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

/// Check a goal's own fields (not its reachability, which is the planner's job).
pub fn goal(g: &v1::Goal) -> Result<[f64; 3], FieldError> {
    if g.id == 0 {
        return Err(FieldError::new("Goal.id", "is 0, must be non-zero"));
    }
    let target = vec3("Goal.target", g.target.as_ref())?;
    if let Some(d) = g.duration {
        let d = finite("Goal.duration", d)?;
        if !(d > 0.0 && d <= 3600.0) {
            return Err(FieldError::new(
                "Goal.duration",
                format!("is {d} s, must be in (0, 3600]"),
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
        assert!(joints("q", &[0.0; 4]).is_ok());
        let e = joints("q", &[0.0; 3]).expect_err("short");
        assert!(e.to_string().contains("3 entries"), "{e}");
        let e = joints("q", &[0.0, f64::NAN, 0.0, 0.0]).expect_err("nan");
        assert_eq!(e.field, "q[1]");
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
