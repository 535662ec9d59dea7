//! The policy of the Python cross-checks (Pinocchio here, MuJoCo in the root `tests/mujoco.rs`,
//! which includes this file): a missing package fails the test with the install hint. Only an
//! explicit `WMRA_SKIP_PYTHON_CHECKS=1` skips it, and then the test says loudly what it skipped
//! and why.

use std::io::Write as _;
use std::process::Command;

/// The opt-out: set to `1` to skip the Python cross-checks.
pub const SKIP_VAR: &str = "WMRA_SKIP_PYTHON_CHECKS";
/// Installs every Python package the tests use (run from the repository root).
pub const INSTALL_HINT: &str = "pip install -r tools/requirements.txt";

/// Whether `check` (a test's description) runs: true when `python3` imports `module`. When it
/// does not, panics with the install hint, or with `WMRA_SKIP_PYTHON_CHECKS=1` prints what was
/// skipped and why and returns false.
#[allow(dead_code)]
pub fn require_module(module: &str, check: &str) -> bool {
    require_imports(Command::new("python3"), module, check, INSTALL_HINT)
}

/// The same for the `imports` (comma-separated modules) of `python` (a `python3` command with
/// its environment), with `hint` as the install hint.
pub fn require_imports(mut python: Command, imports: &str, check: &str, hint: &str) -> bool {
    let why = match python.args(["-c", &format!("import {imports}")]).output() {
        Ok(o) if o.status.success() => return true,
        Ok(o) => {
            let stderr = String::from_utf8_lossy(&o.stderr);
            let last = stderr.lines().rev().find(|l| !l.trim().is_empty());
            format!(
                "python3 cannot import {imports}: {}",
                last.unwrap_or("no error output").trim()
            )
        }
        Err(e) => format!("python3 did not start: {e}"),
    };
    if std::env::var(SKIP_VAR).is_ok_and(|v| v == "1") {
        // Straight to stderr, not `eprintln!`: the test harness would capture that and show it
        // only for a failing test, and a skip must be seen.
        let _ = writeln!(
            std::io::stderr().lock(),
            "\n==================== SKIPPED: {check} ====================\n\
             {why}.\n\
             Skipped because {SKIP_VAR}=1; install with `{hint}` and unset {SKIP_VAR} to run it.\n"
        );
        return false;
    }
    panic!(
        "{check}: {why}. Install with `{hint}` (from the repository root), or set {SKIP_VAR}=1 \
         to skip this check."
    );
}
