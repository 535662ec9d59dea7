//! `wmra diff A.jsonl B.jsonl`: are two records the same, bit for bit? Exit 0 when they are;
//! else the first step and field that differ with both values, and how many steps differ.

use std::path::{Path, PathBuf};

use anyhow::Context;
use wmra_bridge::Line;

/// Arguments of `wmra diff`.
#[derive(Debug, Clone, clap::Args)]
pub struct DiffArgs {
    /// The first record (JSONL, as `--record` writes it).
    pub a: PathBuf,
    /// The second record.
    pub b: PathBuf,
}

/// How two records compare.
#[derive(Debug, Clone, PartialEq)]
pub enum Diff {
    /// Identical, with this many steps.
    Same(usize),
    /// Different.
    Differs {
        /// The first step (line) that differs.
        step: u64,
        /// The field, e.g. `q[2]`, or `line count`.
        field: String,
        /// Its value in A.
        a: String,
        /// Its value in B.
        b: String,
        /// Steps that differ (of those present in both), and the line counts.
        differing: usize,
        /// Lines in A and in B.
        lines: (usize, usize),
    },
}

fn fields(l: &Line) -> Vec<(String, f64)> {
    let mut v = vec![("t".to_string(), l.t)];
    for (name, arr) in [("q", &l.q), ("qd", &l.qd), ("tau", &l.tau)] {
        for (i, x) in arr.iter().enumerate() {
            v.push((format!("{name}[{i}]"), *x));
        }
    }
    v
}

/// Compare two parsed records bit for bit.
pub fn compare(a: &[Line], b: &[Line]) -> Diff {
    let mut first: Option<(u64, String, String, String)> = None;
    let mut differing = 0;
    for (x, y) in a.iter().zip(b) {
        let mut this: Option<(String, String, String)> = None;
        if x.step != y.step {
            this = Some(("step".into(), x.step.to_string(), y.step.to_string()));
        } else {
            for ((name, u), (_, w)) in fields(x).into_iter().zip(fields(y)) {
                if u.to_bits() != w.to_bits() {
                    this = Some((name, format!("{u:?}"), format!("{w:?}")));
                    break;
                }
            }
        }
        if let Some((f, u, w)) = this {
            differing += 1;
            if first.is_none() {
                first = Some((x.step, f, u, w));
            }
        }
    }
    let lines = (a.len(), b.len());
    if first.is_none() && lines.0 != lines.1 {
        let n = lines.0.min(lines.1);
        let step = a.get(n).or(b.get(n)).map_or(n as u64, |l| l.step);
        first = Some((
            step,
            "line count".into(),
            lines.0.to_string(),
            lines.1.to_string(),
        ));
    }
    match first {
        None => Diff::Same(lines.0),
        Some((step, field, a, b)) => Diff::Differs {
            step,
            field,
            a,
            b,
            differing,
            lines,
        },
    }
}

fn read(p: &Path) -> anyhow::Result<Vec<Line>> {
    let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
    wmra_bridge::parse_lines(&text).with_context(|| format!("{}: not a wmra record", p.display()))
}

/// Run `wmra diff`: the exit code (0 identical, 1 different) and the text to print.
pub fn run(args: &DiffArgs) -> anyhow::Result<(i32, String)> {
    let (a, b) = (read(&args.a)?, read(&args.b)?);
    Ok(match compare(&a, &b) {
        Diff::Same(n) => (0, format!("identical: {n} steps\n")),
        Diff::Differs {
            step,
            field,
            a,
            b,
            differing,
            lines,
        } => (
            1,
            format!(
                "differ at step {step}, {field}: {a} vs {b}\n{differing} step(s) differ; {} vs {} lines\n",
                lines.0, lines.1
            ),
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(step: u64, q0: f64) -> Line {
        Line {
            step,
            t: step as f64 * 1e-3,
            q: [q0, 0.0, 0.0, 0.0].into(),
            qd: [0.0; 4].into(),
            tau: [0.0, -0.0, 1.0, 2.0].into(),
        }
    }

    #[test]
    fn identical_records_and_the_first_difference() {
        let a: Vec<Line> = (0..5).map(|k| line(k, 0.1)).collect();
        assert_eq!(compare(&a, &a), Diff::Same(5));
        let mut b = a.clone();
        b[2].q[0] = 0.1 + 1e-16;
        b[4].tau[1] = 0.0; // -0.0 and 0.0 differ in bits
        match compare(&a, &b) {
            Diff::Differs {
                step,
                field,
                differing,
                ..
            } => {
                assert_eq!((step, field.as_str(), differing), (2, "q[0]", 2));
            }
            d => panic!("{d:?}"),
        }
        match compare(&a, &a[..3]) {
            Diff::Differs { step, field, .. } => {
                assert_eq!((step, field.as_str()), (3, "line count"))
            }
            d => panic!("{d:?}"),
        }
    }
}
