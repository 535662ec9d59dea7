//! `wmra model`: a JSON-lines front end to the model core, for other programs.
//!
//! One request per line on stdin, one answer per line on stdout, in order; SI units. Joint
//! vectors have the model's DOF count of entries: `[theta1, theta2, theta3, y_b]` on the
//! straight track, `[theta1, theta2, theta3, s]` on a `[track]`, `[.., s, z_b]` with a `[rail]`
//! (`{"op":"info"}` names them). A bad line gets `{"error": "..."}` and the stream goes on.
//!
//! | op | fields | answer |
//! |----|--------|--------|
//! | `info` | | `dof`, `joint_names`, `position_limits`, `track_length` |
//! | `fk` | `q` | `position`, `transform` (4 rows of 4) |
//! | `ik` | `position`, `track`?, `rail`?, `policy`?, `limits`? | `q` |
//! | `inverse_dynamics` | `q`, `qd`, `qdd` | `tau`, `mass_matrix`, `velocity_terms`, `gravity_terms` |
//! | `forward_dynamics` | `q`, `qd`, `tau` | `qdd` |
//!
//! `ik` chooses the base by `policy`: `"fixed"` (the default when `track` is given) holds it at
//! `track` (and `rail` with a rail); `"nearest"` keeps the feasible base nearest `track`/`rail`;
//! `"manipulability"` maximises the arm's manipulability. Without `policy` and `track` the
//! straight track takes the nearest base level with the target (`y_b` = the target's y,
//! clamped to the track), any other track the most manipulable one.

use std::io::{BufRead, Write};

use serde_json::{json, Value};
use wmra_model::chain::ik::{self, ChainPolicy};
use wmra_model::chain::{dynamics, Chain, S};
use wmra_model::{Vector3, Vector5};

const OPS: &str = "one of info, fk, ik, inverse_dynamics, forward_dynamics";

/// Answer one request line.
pub fn answer(model: &Chain, line: &str) -> Value {
    match answer_inner(model, line) {
        Ok(v) => v,
        Err(e) => json!({ "error": e }),
    }
}

fn numbers(req: &Value, field: &str, n: usize) -> Result<Vec<f64>, String> {
    let v = req
        .get(field)
        .ok_or_else(|| format!("{field}: missing (expected an array of {n} numbers)"))?;
    let arr = v
        .as_array()
        .ok_or_else(|| format!("{field}: expected an array of {n} numbers, got {v}"))?;
    if arr.len() != n {
        return Err(format!("{field}: has {} entries, expected {n}", arr.len()));
    }
    arr.iter()
        .enumerate()
        .map(|(i, x)| {
            let f = x
                .as_f64()
                .ok_or_else(|| format!("{field}[{i}]: expected a number, got {x}"))?;
            if f.is_finite() {
                Ok(f)
            } else {
                Err(format!("{field}[{i}]: is {f}, must be finite"))
            }
        })
        .collect()
}

/// A joint vector of the model's DOF count (slot 4 zero without a rail).
fn joints(model: &Chain, req: &Value, field: &str) -> Result<Vector5<f64>, String> {
    let v = numbers(req, field, model.dof())?;
    let mut q = Vector5::zeros();
    q.as_mut_slice()[..v.len()].copy_from_slice(&v);
    Ok(q)
}

/// The leading `n` x `n` block of a matrix, by rows.
fn rows<const R: usize, const C: usize>(
    m: &nalgebra::SMatrix<f64, R, C>,
    n: usize,
) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| (0..n).map(|j| m[(i, j)]).collect())
        .collect()
}

fn first(v: &Vector5<f64>, dof: usize) -> &[f64] {
    &v.as_slice()[..dof]
}

fn number(req: &Value, field: &str, what: &str) -> Result<Option<f64>, String> {
    match req.get(field) {
        None => Ok(None),
        Some(v) => v
            .as_f64()
            .filter(|f| f.is_finite())
            .map(Some)
            .ok_or_else(|| format!("{field}: expected a finite number ({what}), got {v}")),
    }
}

fn policy(model: &Chain, req: &Value, p: &Vector3<f64>) -> Result<ChainPolicy, String> {
    let track = number(req, "track", "the base's arc length s in metres")?;
    let rail = number(req, "rail", "the rail position z_b in metres")?;
    if rail.is_some() && model.rail().is_none() {
        return Err("rail: the model has no [rail] (4 DOF)".into());
    }
    let s_range = model.position_limits()[S];
    let z_default = model.rail().map_or(0.0, |r| r.range.clamp(0.0));
    let name = match req.get("policy") {
        None => None,
        Some(Value::String(s)) => Some(s.as_str()),
        Some(v) => {
            return Err(format!(
                "policy: expected \"fixed\", \"nearest\" or \"manipulability\", got {v}"
            ))
        }
    };
    match (name, track) {
        (Some("fixed"), None) => {
            Err("track: missing (policy \"fixed\" holds the base at track = s metres)".into())
        }
        (Some("fixed"), Some(s)) | (None, Some(s)) => {
            let z_b = match (model.rail(), rail) {
                (Some(_), None) => return Err(
                    "rail: missing (a fixed base on a model with a [rail] needs rail = z_b metres)"
                        .into(),
                ),
                (_, z) => z.unwrap_or(0.0),
            };
            Ok(ChainPolicy::Fixed { s, z_b })
        }
        (Some("nearest"), _) => Ok(ChainPolicy::Nearest {
            s: track.unwrap_or_else(|| s_range.clamp(if model.is_straight() { p.y } else { 0.0 })),
            z_b: rail.unwrap_or(z_default),
        }),
        (Some("manipulability"), _) => Ok(ChainPolicy::Manipulability),
        (None, None) if rail.is_some() => Err(
            "track: missing (rail = z_b holds the base: give track = s too, or policy \"nearest\" to start the search there)"
                .into(),
        ),
        (None, None) if model.is_straight() => Ok(ChainPolicy::Nearest {
            s: s_range.clamp(p.y),
            z_b: 0.0,
        }),
        (None, None) => Ok(ChainPolicy::Manipulability),
        (Some(other), _) => Err(format!(
            "policy: unknown {other:?} (one of fixed, nearest, manipulability)"
        )),
    }
}

fn answer_inner(model: &Chain, line: &str) -> Result<Value, String> {
    // serde_json refuses NaN/Infinity literals, so non-finite input is caught here too.
    let req: Value = serde_json::from_str(line).map_err(|e| format!("malformed JSON: {e}"))?;
    if !req.is_object() {
        return Err(format!("expected a JSON object, got {req}"));
    }
    let op = req
        .get("op")
        .and_then(Value::as_str)
        .ok_or_else(|| format!("op: missing or not a string ({OPS})"))?;
    let dof = model.dof();
    match op {
        "info" => {
            let lim = model.position_limits();
            Ok(json!({
                "dof": dof,
                "joint_names": model.joint_names(),
                "position_limits": lim[..dof].iter().map(|r| [r.min, r.max]).collect::<Vec<_>>(),
                "track_length": model.track().length(),
            }))
        }
        "fk" => {
            let q = joints(model, &req, "q")?;
            let t = model.tool_transform(&q);
            let p = model.tool_position(&q);
            Ok(json!({ "position": [p.x, p.y, p.z], "transform": rows(&t, 4) }))
        }
        "ik" => {
            let p = Vector3::from_column_slice(&numbers(&req, "position", 3)?);
            let limits = match req.get("limits") {
                None => true,
                Some(Value::Bool(b)) => *b,
                Some(v) => return Err(format!("limits: expected true or false, got {v}")),
            };
            let policy = policy(model, &req, &p)?;
            let q = ik::solve(model, &p, &policy, limits).map_err(|e| e.to_string())?;
            Ok(json!({ "q": first(&q, dof) }))
        }
        "inverse_dynamics" => {
            let q = joints(model, &req, "q")?;
            let qd = joints(model, &req, "qd")?;
            let qdd = joints(model, &req, "qdd")?;
            let t = dynamics::terms(model, &q, &qd);
            let tau = t.mass_matrix * qdd + t.velocity + t.gravity;
            Ok(json!({
                "tau": first(&tau, dof),
                "mass_matrix": rows(&t.mass_matrix, dof),
                "velocity_terms": first(&t.velocity, dof),
                "gravity_terms": first(&t.gravity, dof),
            }))
        }
        "forward_dynamics" => {
            let q = joints(model, &req, "q")?;
            let qd = joints(model, &req, "qd")?;
            let tau = joints(model, &req, "tau")?;
            let qdd =
                dynamics::forward_dynamics(model, &q, &qd, &tau).map_err(|e| e.to_string())?;
            Ok(json!({ "qdd": first(&qdd, dof) }))
        }
        other => Err(format!("op: unknown {other:?} ({OPS})")),
    }
}

/// Serve requests from `input` to `output` until end of input.
pub fn serve(model: &Chain, input: impl BufRead, mut output: impl Write) -> std::io::Result<()> {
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

    fn chair(rail: bool) -> Chain {
        let name = if rail {
            "around-chair-rail.toml"
        } else {
            "around-chair.toml"
        };
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("examples/models")
            .join(name);
        Chain::from_file(&path).expect("example model")
    }

    fn q_of(v: &Value) -> Vec<f64> {
        v["q"]
            .as_array()
            .unwrap_or_else(|| panic!("q in {v}"))
            .iter()
            .map(|x| x.as_f64().expect("num"))
            .collect()
    }

    #[test]
    fn each_op_answers_and_errors_name_the_field() {
        let m = Chain::default();
        let fk = answer(&m, r#"{"op":"fk","q":[0,0,0,0]}"#);
        let p = fk["position"].as_array().expect("position");
        approx::assert_relative_eq!(p[0].as_f64().expect("x"), 0.31, epsilon = 1e-12);
        assert_eq!(fk["transform"].as_array().expect("rows").len(), 4);

        let id = answer(
            &m,
            r#"{"op":"inverse_dynamics","q":[1,0.5,0.5,0.1],"qd":[0,0,0,0],"qdd":[0,0,0,0]}"#,
        );
        assert_eq!(id["tau"], id["gravity_terms"], "at rest tau = G");
        assert_eq!(id["mass_matrix"].as_array().expect("rows").len(), 4);
        let fd = answer(
            &m,
            r#"{"op":"forward_dynamics","q":[1,0.5,0.5,0.1],"qd":[0,0,0,0],"tau":[0,0,0,0]}"#,
        );
        assert_eq!(fd["qdd"].as_array().expect("qdd").len(), 4);

        for (line, needle) in [
            ("not json", "malformed"),
            (r#"{"op":"fk","q":[0,0,0]}"#, "q: has 3 entries, expected 4"),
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
            (
                r#"{"op":"ik","position":[0.2,0.1,0.2],"rail":0.1}"#,
                "no [rail]",
            ),
            (
                r#"{"op":"ik","position":[0.2,0.1,0.2],"policy":"fixed"}"#,
                "track: missing",
            ),
            (
                r#"{"op":"ik","position":[0.2,0.1,0.2],"policy":"best"}"#,
                "policy: unknown",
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
        let m = Chain::default();
        let v = answer(&m, r#"{"op":"ik","position":[0.2,0.3,0.25]}"#);
        let q = m.joints("q", &q_of(&v)).expect("4 entries");
        approx::assert_relative_eq!(
            m.tool_position(&q),
            Vector3::new(0.2, 0.3, 0.25),
            epsilon = 1e-9
        );
        let v = answer(
            &m,
            r#"{"op":"ik","position":[0.31,0,0.1],"track":0,"limits":false}"#,
        );
        assert!(v.get("q").is_some(), "{v}");
    }

    #[test]
    fn the_chain_models_answer_with_their_dof() {
        for rail in [false, true] {
            let m = chair(rail);
            let dof = m.dof();
            let info = answer(&m, r#"{"op":"info"}"#);
            assert_eq!(info["dof"], dof);
            assert_eq!(info["joint_names"][3], "s");
            let target = "[-0.45,0.80,0.15]";
            for policy in ["", r#","policy":"manipulability""#] {
                let v = answer(&m, &format!(r#"{{"op":"ik","position":{target}{policy}}}"#));
                let q = m.joints("q", &q_of(&v)).expect("dof entries");
                approx::assert_relative_eq!(
                    m.tool_position(&q),
                    Vector3::new(-0.45, 0.80, 0.15),
                    epsilon = 1e-9
                );
                let fk = answer(&m, &format!(r#"{{"op":"fk","q":{}}}"#, json!(q_of(&v))));
                let p = fk["position"][1].as_f64().expect("y");
                approx::assert_relative_eq!(p, 0.80, epsilon = 1e-9);
            }
            let zeros = json!(vec![0.0; dof]);
            let q = json!([0.5, 0.6, 0.9, 1.0, 0.0][..dof].to_vec());
            let id = answer(
                &m,
                &format!(r#"{{"op":"inverse_dynamics","q":{q},"qd":{zeros},"qdd":{zeros}}}"#),
            );
            assert_eq!(id["tau"].as_array().expect("tau").len(), dof, "{id}");
            assert_eq!(id["mass_matrix"][0].as_array().expect("row").len(), dof);
            let fd = answer(
                &m,
                &format!(
                    r#"{{"op":"forward_dynamics","q":{q},"qd":{zeros},"tau":{}}}"#,
                    id["tau"]
                ),
            );
            for x in fd["qdd"].as_array().expect("qdd") {
                assert!(x.as_f64().expect("num").abs() < 1e-9, "{fd}");
            }
        }
        let m = chair(true);
        let v = answer(
            &m,
            r#"{"op":"ik","position":[-0.45,0.80,0.15],"track":1.0}"#,
        );
        assert!(
            v["error"]
                .as_str()
                .expect("error")
                .contains("rail: missing"),
            "{v}"
        );
        let short = answer(&m, r#"{"op":"fk","q":[0,0,0,0]}"#);
        assert!(
            short["error"]
                .as_str()
                .expect("error")
                .contains("expected 5"),
            "{short}"
        );
    }

    #[test]
    fn the_stream_goes_on_after_errors() {
        let m = Chain::default();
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
