//! `wmra-testkit`: the helpers every test suite of the workspace uses, in one place (a
//! dev-dependency only; it panics, as a test helper does, instead of returning errors).
//!
//! - [`within`]: a wait bounded by [`BOUND`], whose panic names what was waited for;
//! - [`scratch`]: a fresh directory for one test's files;
//! - [`goal`]: a goal with the fields a test sets, the rest at their defaults.

use std::future::Future;
use std::path::PathBuf;
use std::time::Duration;

use wmra_proto::v1;

/// How long a test waits for anything on the bus (a service to come up, a message, a run to
/// end) before it fails naming what it waited for.
pub const BOUND: Duration = Duration::from_secs(30);

/// `f`, or a panic `timed out after 30s: {what}` once [`BOUND`] has passed.
pub async fn within<F: Future>(what: &str, f: F) -> F::Output {
    within_for(BOUND, what, f).await
}

/// `f`, or a panic `timed out after {bound:?}: {what}` once `bound` has passed.
pub async fn within_for<F: Future>(bound: Duration, what: &str, f: F) -> F::Output {
    match tokio::time::timeout(bound, f).await {
        Ok(v) => v,
        Err(_) => panic!("timed out after {bound:?}: {what}"),
    }
}

/// A fresh, empty directory `wmra-test-{name}-{pid}` under the system's temp directory.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("wmra-test-{name}-{}", std::process::id()));
    // A previous run's directory of the same pid (rare) is replaced.
    let _ = std::fs::remove_dir_all(&dir);
    if let Err(e) = std::fs::create_dir_all(&dir) {
        panic!("scratch directory {}: {e}", dir.display());
    }
    dir
}

/// Goal `id` to `target` (m, chair frame) from `source` (its header's publisher): the default
/// planner and duration, admitted as soon as it arrives, no options, no via points.
pub fn goal(source: &str, id: u64, target: [f64; 3]) -> v1::Goal {
    v1::Goal {
        header: Some(wmra_proto::header(source)),
        id,
        target: Some(wmra_proto::check::to_vec3(target)),
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scratch_is_fresh_and_empty() {
        let d = scratch("testkit");
        std::fs::write(d.join("x"), "x").expect("write");
        let again = scratch("testkit");
        assert_eq!(d, again);
        assert_eq!(std::fs::read_dir(&again).expect("dir").count(), 0);
    }

    #[test]
    fn a_goal_has_what_was_given_and_defaults() {
        let g = goal("test", 3, [0.1, 0.2, 0.3]);
        assert_eq!(g.id, 3);
        assert_eq!(wmra_proto::check::goal(&g).expect("valid"), [0.1, 0.2, 0.3]);
        assert_eq!(g.duration, None);
        assert!(g.planner.is_empty());
    }

    #[tokio::test]
    #[should_panic(expected = "timed out after 10ms: nothing")]
    async fn within_names_what_it_waited_for() {
        within_for(
            Duration::from_millis(10),
            "nothing",
            std::future::pending::<()>(),
        )
        .await;
    }

    #[tokio::test]
    async fn within_returns_what_came_in_time() {
        assert_eq!(within("a value", async { 7 }).await, 7);
    }
}
