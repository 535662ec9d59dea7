//! `wmra model`: a JSON-lines front end to the model core, for other programs.
//!
//! One request per line on stdin, one answer per line on stdout, in order; SI units and the
//! joint order `[theta1, theta2, theta3, y_b]`. A bad line gets `{"error": "..."}` and the
//! stream goes on.

use std::io::{BufRead, Write};

use serde_json::{json, Value};
use wmra_model::ik::{self, IkOptions, TrackPolicy};
use wmra_model::{dynamics, kinematics, Model, Vector3, Vector4};

/// Answer one request line.
pub fn answer(model: &Model, line: &str) -> Value {
    match answer_inner(model, line) {
        Ok(v) => v,
        Err(e) => json!({ "error": e }),
    }
}

fn vector<const N: usize>(req: &Value, field: &str) -> Result<[f64; N], String> {
    let v = req
        .get(field)
        .ok_or_else(|| format!("{field}: missing (expected an array of {N} numbers)"))?;
    let arr = v
        .as_array()
        .ok_or_else(|| format!("{field}: expected an array of {N} numbers, got {v}"))?;
    if arr.len() != N {
        return Err(format!("{field}: has {} entries, expected {N}", arr.len()));
    }
    let mut out = [0.0; N];
    for (i, (o, x)) in out.iter_mut().zip(arr).enumerate() {
        let f = x
            .as_f64()
            .ok_or_else(|| format!("{field}[{i}]: expected a number, got {x}"))?;
        if !f.is_finite() {
            return Err(format!("{field}[{i}]: is {f}, must be finite"));
        }
        *o = f;
    }
    Ok(out)
}

fn matrix_rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R)
        .map(|i| (0..C).map(|j| m[(i, j)]).collect())
        .collect()
}

fn answer_inner(model: &Model, line: &str) -> Result<Value, String> {
    // serde_json refuses NaN/Infinity literals, so non-finite input is caught here too.
    let req: Value = serde_json::from_str(line).map_err(|e| format!("malformed JSON: {e}"))?;
    if !req.is_object() {
        return Err(format!("expected a JSON object, got {req}"));
    }
    let op = req
        .get("op")
        .and_then(Value::as_str)
        .ok_or("op: missing or not a string (one of fk, ik, inverse_dynamics, forward_dynamics)")?;
    match op {
        "fk" => {
            let q = Vector4::from(vector::<4>(&req, "q")?);
            let t = kinematics::tool_transform(model, &q);
            let p = kinematics::tool_position(model, &q);
            Ok(json!({ "position": [p.x, p.y, p.z], "transform": matrix_rows(&t) }))
        }
        "ik" => {
            let p = Vector3::from(vector::<3>(&req, "position")?);
            let limits = match req.get("limits") {
                None => true,
                Some(Value::Bool(b)) => *b,
                Some(v) => return Err(format!("limits: expected true or false, got {v}")),
            };
            let track = match req.get("track") {
                None => None,
                Some(v) => {
                    let y = v.as_f64().ok_or_else(|| {
                        format!("track: expected a number (y_b in metres), got {v}")
                    })?;
                    Some(y)
                }
            };
            let opts = IkOptions {
                limits,
                track: match track {
                    Some(y) => TrackPolicy::Fixed(y),
                    // Free base: as near as the limits allow to level with the target.
                    None => {
                        TrackPolicy::Nearest(model.limits().position[wmra_model::Y_B].clamp(p.y))
                    }
                },
            };
            let q = ik::solve(model, &p, &opts).map_err(|e| e.to_string())?;
            Ok(json!({ "q": [q[0], q[1], q[2], q[3]] }))
        }
        "inverse_dynamics" => {
            let q = Vector4::from(vector::<4>(&req, "q")?);
            let qd = Vector4::from(vector::<4>(&req, "qd")?);
            let qdd = Vector4::from(vector::<4>(&req, "qdd")?);
            let t = dynamics::terms(model, &q, &qd);
            let tau = t.mass_matrix * qdd + t.velocity + t.gravity;
            Ok(json!({
                "tau": tau.as_slice(),
                "mass_matrix": matrix_rows(&t.mass_matrix),
                "velocity_terms": t.velocity.as_slice(),
                "gravity_terms": t.gravity.as_slice(),
            }))
        }
        "forward_dynamics" => {
            let q = Vector4::from(vector::<4>(&req, "q")?);
            let qd = Vector4::from(vector::<4>(&req, "qd")?);
            let tau = Vector4::from(vector::<4>(&req, "tau")?);
            let qdd =
                dynamics::forward_dynamics(model, &q, &qd, &tau).map_err(|e| e.to_string())?;
            Ok(json!({ "qdd": qdd.as_slice() }))
        }
        other => Err(format!(
            "op: unknown {other:?} (one of fk, ik, inverse_dynamics, forward_dynamics)"
        )),
    }
}

/// Serve requests from `input` to `output` until end of input.
pub fn serve(model: &Model, input: impl BufRead, mut output: impl Write) -> std::io::Result<()> {
    for line in input.lines() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let v = answer(model, &line);
        writeln!(output, "{v}")?;
        output.flush()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_op_answers_and_errors_name_the_field() {
        let m = Model::default();
        let fk = answer(&m, r#"{"op":"fk","q":[0,0,0,0]}"#);
        let p = fk["position"].as_array().expect("position");
        approx::assert_relative_eq!(p[0].as_f64().expect("x"), 0.31, epsilon = 1e-12);
        assert_eq!(fk["transform"].as_array().expect("rows").len(), 4);

        let id = answer(
            &m,
            r#"{"op":"inverse_dynamics","q":[1,0.5,0.5,0.1],"qd":[0,0,0,0],"qdd":[0,0,0,0]}"#,
        );
        assert_eq!(id["tau"], id["gravity_terms"], "at rest tau = G");
        let fd = answer(
            &m,
            r#"{"op":"forward_dynamics","q":[1,0.5,0.5,0.1],"qd":[0,0,0,0],"tau":[0,0,0,0]}"#,
        );
        assert_eq!(fd["qdd"].as_array().expect("qdd").len(), 4);

        for (line, needle) in [
            ("not json", "malformed"),
            (r#"{"op":"fk","q":[0,0,0]}"#, "q: has 3 entries"),
            (r#"{"op":"fk","q":[0,0,"x",0]}"#, "q[2]"),
            (r#"{"op":"fk","q":[0,0,NaN,0]}"#, "malformed"),
            (r#"{"op":"warp"}"#, "unknown"),
            (r#"{"q":[0,0,0,0]}"#, "op: missing"),
            (r#"[1,2]"#, "JSON object"),
            (r#"{"op":"ik","position":[5,0,0]}"#, "reach"),
            (
                r#"{"op":"ik","position":[0.2,0.1,0.2],"limits":"no"}"#,
                "limits",
            ),
        ] {
            let v = answer(&m, line);
            let e = v["error"]
                .as_str()
                .unwrap_or_else(|| panic!("{line} -> {v}"));
            assert!(e.contains(needle), "{line} -> {e}");
        }
    }

    #[test]
    fn ik_roundtrips_through_fk() {
        let m = Model::default();
        let v = answer(&m, r#"{"op":"ik","position":[0.2,0.3,0.25]}"#);
        let q: Vec<f64> = v["q"]
            .as_array()
            .expect("q")
            .iter()
            .map(|x| x.as_f64().expect("num"))
            .collect();
        let p = kinematics::tool_position(&m, &Vector4::from_column_slice(&q));
        approx::assert_relative_eq!(p, Vector3::new(0.2, 0.3, 0.25), epsilon = 1e-9);
        let v = answer(
            &m,
            r#"{"op":"ik","position":[0.31,0,0.1],"track":0,"limits":false}"#,
        );
        assert!(v.get("q").is_some(), "{v}");
    }

    #[test]
    fn the_stream_goes_on_after_errors() {
        let m = Model::default();
        let input = "garbage\n{\"op\":\"fk\",\"q\":[0,0,0,0]}\n\n{\"op\":\"nope\"}\n";
        let mut out = Vec::new();
        serve(&m, input.as_bytes(), &mut out).expect("serves");
        let lines: Vec<&str> = std::str::from_utf8(&out).expect("utf8").lines().collect();
        assert_eq!(lines.len(), 3);
        assert!(
            lines[0].contains("error")
                && lines[1].contains("position")
                && lines[2].contains("error")
        );
    }
}
