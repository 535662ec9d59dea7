//! `wmra sweep`: a small grid (2 goals × 2 durations × 2 gains, one goal out of reach) runs in
//! order, the failing runs say why, and sampled rows are byte for byte what their own
//! `wmra run --record` (on the bus) writes; a `[[run]]` list (payload, explicit gains, an
//! invalid combination) matches `wmra run --fused` with the equivalent files; bad files are
//! refused before anything runs, naming the key.

mod common;

use std::path::Path;

use common::{read_record, scratch, wmra};
use wmra::sweep::Sweep;

/// A minimal CSV reader (quoted fields with doubled quotes).
fn csv(text: &str) -> Vec<Vec<String>> {
    text.lines()
        .map(|line| {
            let mut out = Vec::new();
            let mut cur = String::new();
            let mut quoted = false;
            let mut chars = line.chars().peekable();
            while let Some(c) = chars.next() {
                match (c, quoted) {
                    ('"', true) if chars.peek() == Some(&'"') => {
                        cur.push('"');
                        chars.next();
                    }
                    ('"', _) => quoted = !quoted,
                    (',', false) => out.push(std::mem::take(&mut cur)),
                    _ => cur.push(c),
                }
            }
            out.push(cur);
            out
        })
        .collect()
}

struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn read(path: &Path) -> Self {
        let text = std::fs::read_to_string(path).expect("results.csv");
        let mut all = csv(&text);
        let header = all.remove(0);
        for r in &all {
            assert_eq!(r.len(), header.len(), "row {r:?}");
        }
        Self { header, rows: all }
    }
    fn get(&self, row: usize, col: &str) -> &str {
        let c = self
            .header
            .iter()
            .position(|h| h == col)
            .unwrap_or_else(|| panic!("no column {col} in {:?}", self.header));
        &self.rows[row][c]
    }
    fn num(&self, row: usize, col: &str) -> f64 {
        self.get(row, col)
            .parse()
            .unwrap_or_else(|_| panic!("row {row} {col} = {:?}", self.get(row, col)))
    }
}

fn sweep(file: &Path, out: &Path) -> std::process::Output {
    wmra()
        .args(["sweep", file.to_str().expect("utf8"), "--out"])
        .arg(out)
        .args(["--jobs", "2", "--records"])
        .output()
        .expect("wmra sweep")
}

fn bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

const GOALS: [[f64; 3]; 2] = [[0.20, 0.30, 0.25], [1.0, 0.2, 0.2]];
const DURATIONS: [f64; 2] = [0.5, 0.8];
const FREQUENCIES: [f64; 2] = [20.0, 40.0];

#[test]
fn grid_rows_are_in_order_and_equal_their_own_bus_runs() {
    let dir = scratch("sweep-grid");
    let file = dir.join("grid.toml");
    // Keys in the file in another order than the documented nesting (goal, duration,
    // natural_frequency): the order must not depend on it.
    std::fs::write(
        &file,
        "[base]\npath = \"quintic\"\n\n[grid]\nnatural_frequency = [20.0, 40.0]\nduration = [0.5, 0.8]\ngoal = [[0.20, 0.30, 0.25], [1.0, 0.2, 0.2]]\n",
    )
    .expect("write");
    let out = dir.join("out");
    let o = sweep(&file, &out);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("8 runs: 4 succeeded, 4 failed"), "{stdout}");
    assert!(out.join("summary.png").is_file());
    let t = Table::read(&out.join("results.csv"));
    assert_eq!(t.rows.len(), 8);
    assert_eq!(
        t.header[..6],
        [
            "index",
            "goal_x",
            "goal_y",
            "goal_z",
            "duration",
            "natural_frequency"
        ]
    );
    for i in 0..8 {
        let (g, d, w) = (GOALS[i / 4], DURATIONS[(i / 2) % 2], FREQUENCIES[i % 2]);
        assert_eq!(t.get(i, "index"), i.to_string());
        assert_eq!(t.num(i, "goal_x"), g[0], "row {i}");
        assert_eq!(t.num(i, "duration"), d, "row {i}");
        assert_eq!(t.num(i, "natural_frequency"), w, "row {i}");
        let ok = i < 4;
        assert_eq!(t.get(i, "success"), ok.to_string(), "row {i}");
        if ok {
            assert!(t.get(i, "reason").contains("reached"), "row {i}");
            assert!(t.num(i, "final_error_m") < 1e-3, "row {i}");
            assert!(t.num(i, "settle_s") >= 0.0, "row {i}");
            approx::assert_relative_eq!(t.num(i, "motion_s"), d, epsilon = 1e-9);
        } else {
            let why = t.get(i, "reason");
            assert!(
                why.contains("rejected") && why.contains("out_of_reach"),
                "{why}"
            );
            assert_eq!(t.get(i, "settle_s"), "", "row {i}");
            assert_eq!(t.get(i, "motion_s"), "", "row {i}");
        }
        // The measurements are those of the record.
        let rec = read_record(&out.join("runs").join(format!("{i}.jsonl")));
        assert_eq!(t.num(i, "steps") as usize, rec.len() - 1, "row {i}");
        let peak = rec.iter().map(|l| l.tau[1].abs()).fold(0.0, f64::max);
        assert_eq!(t.num(i, "peak_tau_theta2_nm"), peak, "row {i}");
        let energy: f64 = rec[..rec.len() - 1]
            .iter()
            .map(|l| (0..4).map(|j| (l.tau[j] * l.qd[j]).abs()).sum::<f64>() * 0.001)
            .sum();
        approx::assert_relative_eq!(t.num(i, "energy_j"), energy, max_relative = 1e-9);
    }

    // Sampled rows against their own `wmra run --record` on the bus: a run that reaches its
    // goal and one that is rejected.
    let gains = |w: f64| {
        let p = dir.join(format!("gains-{w}.toml"));
        std::fs::write(
            &p,
            format!(
                "kp = [{0:?}, {0:?}, {0:?}, {0:?}]\nkd = [{1:?}, {1:?}, {1:?}, {1:?}]\n",
                w * w,
                2.0 * w
            ),
        )
        .expect("write");
        p
    };
    for i in [3usize, 6] {
        let (g, d, w) = (GOALS[i / 4], DURATIONS[(i / 2) % 2], FREQUENCIES[i % 2]);
        let rec = dir.join(format!("bus-{i}.jsonl"));
        let o = wmra()
            .args(["run", "--goal", &format!("{},{},{}", g[0], g[1], g[2])])
            .args(["--duration", &d.to_string(), "--path", "quintic"])
            .arg("--dynamics-params")
            .arg(gains(w))
            .arg("--record")
            .arg(&rec)
            .args(["--run", &format!("t-sweep-{i}"), "--timeout", "240"])
            .output()
            .expect("wmra run");
        assert_eq!(o.status.success(), i < 4, "run {i}: {o:?}");
        assert!(
            bytes(&rec) == bytes(&out.join("runs").join(format!("{i}.jsonl"))),
            "row {i}: the sweep's record differs from wmra run's"
        );
    }
}

#[test]
fn run_list_matches_fused_runs_with_the_equivalent_files() {
    let dir = scratch("sweep-list");
    let file = dir.join("list.toml");
    std::fs::write(
        &file,
        "[base]\ngoal = [0.15, 0.25, 0.20]\nduration = 0.6\nnatural_frequency = 25.0\n\n\
         [[run]]\npayload = 0.3\n\n\
         [[run]]\nkd = [40.0, 40.0, 40.0, 40.0]\nsubsteps = 2\n\n\
         [[run]]\ntrack_policy = \"fixed\"\n\n\
         [[run]]\ntrack_position = 0.25\n",
    )
    .expect("write");
    let out = dir.join("out");
    let o = sweep(&file, &out);
    assert!(o.status.success(), "{o:?}");
    let t = Table::read(&out.join("results.csv"));
    assert_eq!(t.rows.len(), 4);
    assert_eq!(t.get(0, "payload"), "0.3");
    assert_eq!(t.get(1, "kd_theta1"), "40");
    // The gains of run 1: kp from natural_frequency, kd explicit.
    assert_eq!(t.get(1, "success"), "true");
    // An invalid combination is a failing row, not an error.
    assert_eq!(t.get(2, "success"), "false");
    assert!(
        t.get(2, "reason").contains("track_position"),
        "{:?}",
        t.rows[2]
    );
    assert!(!out.join("runs").join("2.jsonl").exists());
    assert_eq!(t.get(3, "success"), "true");

    std::fs::write(
        dir.join("payload.toml"),
        "[bodies.payload]\nmass = 0.3\ncom = [0.0, 0.0, 0.0]\ninertia = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n",
    )
    .expect("write");
    std::fs::write(
        dir.join("g25.toml"),
        "kp = [625.0, 625.0, 625.0, 625.0]\nkd = [50.0, 50.0, 50.0, 50.0]\n",
    )
    .expect("write");
    std::fs::write(
        dir.join("g25kd40.toml"),
        "kp = [625.0, 625.0, 625.0, 625.0]\nkd = [40.0, 40.0, 40.0, 40.0]\n",
    )
    .expect("write");
    let cases: [(usize, &[&str]); 3] = [
        (
            0,
            &["--model", "payload.toml", "--dynamics-params", "g25.toml"],
        ),
        (1, &["--dynamics-params", "g25kd40.toml", "--substeps", "2"]),
        (3, &["--dynamics-params", "g25.toml", "--track", "0.25"]),
    ];
    for (i, extra) in cases {
        let rec = dir.join(format!("fused-{i}.jsonl"));
        let o = wmra()
            .current_dir(&dir)
            .args([
                "run",
                "--fused",
                "--goal",
                "0.15,0.25,0.20",
                "--duration",
                "0.6",
            ])
            .args(extra)
            .arg("--record")
            .arg(&rec)
            .output()
            .expect("wmra run --fused");
        assert!(o.status.success(), "run {i}: {o:?}");
        assert!(
            bytes(&rec) == bytes(&out.join("runs").join(format!("{i}.jsonl"))),
            "row {i}: the sweep's record differs from wmra run --fused's"
        );
    }
}

fn refused(text: &str) -> String {
    Sweep::from_toml_str(text, Path::new("."))
        .expect_err("the file is refused")
        .to_string()
}

#[test]
fn bad_files_are_refused_naming_the_key() {
    let grid = "[grid]\ngoal = [[0.2, 0.3, 0.25]]\n";
    // Unknown keys, wherever they are.
    let e = refused(&format!("[base]\ngaol = [0.2, 0.3, 0.25]\n{grid}"));
    assert!(e.contains("gaol"), "{e}");
    let e = refused("[grid]\ngoal = [[0.2, 0.3, 0.25]]\nnatural_freq = [1.0]\n");
    assert!(e.contains("natural_freq"), "{e}");
    let e = refused(&format!(
        "{grid}[[run]]\npayload = 0.1\n[[run]]\nmass = 0.1\n"
    ));
    assert!(e.contains("mass"), "{e}");
    let e = refused(&format!("[bas]\ndt = 0.001\n{grid}"));
    assert!(e.contains("bas"), "{e}");
    // Out of bounds: the key, the first run using the value, where it is written, the bound.
    let e = refused("[grid]\ngoal = [[0.2, 0.3, 0.25], [0.1, 0.2, 0.2]]\ndt = [0.001, 0.5]\n");
    assert!(
        e.contains("run 1 ") && e.contains("[grid] dt, value 2 of 2") && e.contains("dt = 0.5"),
        "{e}"
    );
    assert!(e.contains("(0, 0.1]"), "{e}");
    let e = refused(&format!(
        "{grid}[[run]]\npayload = 0.1\n[[run]]\npayload = 0.1\n[[run]]\npayload = -1.0\n"
    ));
    assert!(
        e.contains("run 2 ") && e.contains("[[run]] 2") && e.contains("payload = -1"),
        "{e}"
    );
    assert!(e.contains(">= 0") || e.contains("[0, 100]"), "{e}");
    let e = refused(&format!("[base]\nduration = 0.0\n{grid}"));
    assert!(e.contains("[base]") && e.contains("duration"), "{e}");
    let e = refused(&format!("[base]\nsubsteps = 0\n{grid}"));
    assert!(e.contains("substeps") && e.contains("1..=1000"), "{e}");
    // Empty grid list, empty sweep.
    let e = refused("[grid]\ngoal = [[0.2, 0.3, 0.25]]\nduration = []\n");
    assert!(e.contains("duration") && e.contains("empty"), "{e}");
    let e = refused("[base]\ngoal = [0.2, 0.3, 0.25]\n");
    assert!(e.contains("nothing to sweep"), "{e}");
    // Conflicts.
    let e = refused(&format!("{grid}[[run]]\ngoal = [0.1, 0.2, 0.2]\n"));
    assert!(e.contains("[[run]] 0") && e.contains("goal"), "{e}");
    let e = refused(&format!(
        "[base]\nnatural_frequency = 20.0\nkp = [1.0, 1.0, 1.0, 1.0]\n{grid}"
    ));
    assert!(e.contains("natural_frequency"), "{e}");
    let e = refused("[grid]\nduration = [1.0]\n");
    assert!(e.contains("goal"), "{e}");
    let e = refused(&format!("[base]\nmodel = \"no-such-model.toml\"\n{grid}"));
    assert!(
        e.contains("model") && e.contains("no-such-model.toml"),
        "{e}"
    );

    // On the command line: exit code 2, the key in the message, nothing written.
    let dir = scratch("sweep-bad");
    let file = dir.join("bad.toml");
    std::fs::write(
        &file,
        "[grid]\ngoal = [[0.2, 0.3, 0.25]]\nsubsteps = [1, 5000]\n",
    )
    .expect("write");
    let out = dir.join("out");
    let o = sweep(&file, &out);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("substeps = 5000"), "{err}");
    assert!(!out.exists());
}

#[test]
fn grid_times_list_order_is_documented() {
    let s = Sweep::from_toml_str(
        "[base]\ngoal = [0.2, 0.3, 0.25]\n[grid]\npayload = [0.0, 0.1]\nduration = [1.0, 2.0, 3.0]\n[[run]]\nsubsteps = 1\n[[run]]\nsubsteps = 2\n",
        Path::new("."),
    )
    .expect("valid");
    assert_eq!(s.runs.len(), 12);
    assert_eq!(s.swept, ["duration", "substeps", "payload"]);
    for (i, r) in s.runs.iter().enumerate() {
        assert_eq!(r.index, i);
        // duration (key order before payload) slowest, then payload, then the list.
        assert_eq!(r.layer.duration, Some([1.0, 2.0, 3.0][i / 4]));
        assert_eq!(r.layer.payload, Some([0.0, 0.1][(i / 2) % 2]));
        assert_eq!(r.layer.substeps, Some([1, 2][i % 2]));
    }
}
