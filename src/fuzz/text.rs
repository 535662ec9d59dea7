//! Structure-aware mutation of TOML files and JSON lines: the valid seed is parsed, one value
//! (anywhere in the tree) is replaced by NaN, ±inf, a huge or negative number, a value of the
//! wrong type, a vector of the wrong length, a long string or a huge array, or a key is deleted
//! or an unknown one added, and the document is written out again.

use rand::rngs::StdRng;
use rand::Rng;

fn toml_breaker(rng: &mut StdRng) -> toml::Value {
    use toml::Value as V;
    match rng.random_range(0..16) {
        0 => V::Float(f64::NAN),
        1 => V::Float(f64::INFINITY),
        2 => V::Float(f64::NEG_INFINITY),
        3 => V::Float(-1.0),
        4 => V::Float(0.0),
        5 => V::Float(1e308),
        6 => V::Integer(-1),
        7 => V::Integer(i64::MAX),
        8 => V::Integer(0),
        9 => V::String("x".repeat(rng.random_range(0..300))),
        10 => V::Boolean(rng.random()),
        11 => V::Array(Vec::new()),
        12 => {
            let n = [1, 2, 3, 5, 7][rng.random_range(0..5)];
            V::Array(
                (0..n)
                    .map(|_| V::Float(rng.random_range(-10.0..10.0)))
                    .collect(),
            )
        }
        13 => V::Array(vec![V::Float(0.1); rng.random_range(100..5000)]),
        14 => V::Table(toml::Table::new()),
        _ => V::Float(rng.random_range(-1e6..1e6)),
    }
}

/// Every path to a value in the tree (keys and array indices).
#[derive(Debug, Clone)]
enum Step {
    Key(String),
    Index(usize),
}

fn paths_toml(v: &toml::Value, at: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    out.push(at.clone());
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                at.push(Step::Key(k.clone()));
                paths_toml(x, at, out);
                at.pop();
            }
        }
        toml::Value::Array(a) => {
            for (i, x) in a.iter().enumerate().take(64) {
                at.push(Step::Index(i));
                paths_toml(x, at, out);
                at.pop();
            }
        }
        _ => {}
    }
}

fn get_toml<'a>(v: &'a mut toml::Value, path: &[Step]) -> Option<&'a mut toml::Value> {
    let mut cur = v;
    for s in path {
        cur = match (s, cur) {
            (Step::Key(k), toml::Value::Table(t)) => t.get_mut(k)?,
            (Step::Index(i), toml::Value::Array(a)) => a.get_mut(*i)?,
            _ => return None,
        };
    }
    Some(cur)
}

/// A TOML seed with one to three values broken; `None` when the seed does not parse.
pub fn mutate_toml(rng: &mut StdRng, seed: &str) -> Option<String> {
    let mut doc = toml::Value::Table(toml::from_str::<toml::Table>(seed).ok()?);
    for _ in 0..rng.random_range(1..=3) {
        let mut paths = Vec::new();
        paths_toml(&doc, &mut Vec::new(), &mut paths);
        let path = paths[rng.random_range(0..paths.len())].clone();
        let Some(target) = get_toml(&mut doc, &path) else {
            continue;
        };
        match (rng.random_range(0..10), target) {
            (0, toml::Value::Table(t)) if !t.is_empty() => {
                let k = t.keys().nth(rng.random_range(0..t.len())).cloned();
                if let Some(k) = k {
                    t.remove(&k);
                }
            }
            (1, toml::Value::Table(t)) => {
                t.insert("unknown_key".into(), toml_breaker(rng));
            }
            (2, toml::Value::Array(a))
                if !a.is_empty()
                    && !matches!(a[0], toml::Value::Array(_) | toml::Value::Table(_)) =>
            {
                let x = a[0].clone();
                let n = rng.random_range(1..200);
                a.extend(std::iter::repeat_n(x, n));
            }
            (3, toml::Value::Array(a)) => {
                a.pop();
            }
            (_, t) if !path.is_empty() => *t = toml_breaker(rng),
            _ => {}
        }
    }
    toml::to_string(&doc).ok()
}

/// Text markers replaced after serialising (JSON has no NaN or inf; these are the literals a
/// client might still send).
const JSON_LITERALS: [&str; 8] = [
    "NaN",
    "Infinity",
    "-Infinity",
    "1e999",
    "-1e999",
    "1e308",
    "-0",
    "123456789012345678901234567890",
];

fn json_breaker(rng: &mut StdRng) -> serde_json::Value {
    use serde_json::json;
    match rng.random_range(0..12) {
        0 => json!(format!(
            "\u{1}LIT{}",
            rng.random_range(0..JSON_LITERALS.len())
        )),
        1 => json!(-1.0),
        2 => json!(0),
        3 => json!(1e300),
        4 => json!("x".repeat(rng.random_range(0..200))),
        5 => json!(null),
        6 => json!(true),
        7 => json!([]),
        8 => {
            let n = [1, 2, 3, 5, 6][rng.random_range(0..5)];
            serde_json::Value::Array(
                (0..n)
                    .map(|_| json!(rng.random_range(-10.0..10.0)))
                    .collect(),
            )
        }
        9 => serde_json::Value::Array(vec![json!(0.5); rng.random_range(100..3000)]),
        10 => json!({}),
        _ => json!(rng.random_range(-1e3..1e3)),
    }
}

/// A JSON-line seed with one value broken (or a key deleted / added).
pub fn mutate_json(rng: &mut StdRng, seed: &str) -> Option<String> {
    let mut doc: serde_json::Value = serde_json::from_str(seed).ok()?;
    let obj = doc.as_object_mut()?;
    let keys: Vec<String> = obj.keys().cloned().collect();
    match rng.random_range(0..8) {
        0 if !keys.is_empty() => {
            obj.remove(&keys[rng.random_range(0..keys.len())]);
        }
        1 => {
            obj.insert("extra".into(), json_breaker(rng));
        }
        _ if !keys.is_empty() => {
            let k = &keys[rng.random_range(0..keys.len())];
            if let Some(v) = obj.get_mut(k) {
                match v {
                    serde_json::Value::Array(a) if !a.is_empty() && rng.random_bool(0.5) => {
                        let i = rng.random_range(0..a.len());
                        a[i] = json_breaker(rng);
                    }
                    _ => *v = json_breaker(rng),
                }
            }
        }
        _ => {}
    }
    let mut text = serde_json::to_string(&doc).ok()?;
    for (i, lit) in JSON_LITERALS.iter().enumerate() {
        text = text.replace(&format!("\"\\u0001LIT{i}\""), lit);
    }
    Some(text)
}
