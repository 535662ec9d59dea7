//! Zenoh's runtimes in a process. Zenoh runs its tasks on runtimes of its own (receiving,
//! sending, accepting, ...), several threads in all, configured once per process from the
//! `ZENOH_RUNTIME` environment variable at their first use. A message received crosses from
//! the thread that polls the socket to the one that decodes it and then to the service's task;
//! on a host whose processes share a few cores each crossing is a context switch.
//! [`ZenohRuntime::Single`] folds them into one runtime with one worker: one crossing less per
//! hop (the same-host setting; BENCHMARKS.md has the figures).

/// How Zenoh's runtimes are laid out in this process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum ZenohRuntime {
    /// Zenoh's own layout (several runtimes and threads).
    #[default]
    Zenoh,
    /// One runtime with one worker thread for all of Zenoh's tasks: the fastest setting for
    /// services in separate processes on one host; slower for several sessions in one process
    /// (the embedded run).
    Single,
}

/// The `ZENOH_RUNTIME` value of [`ZenohRuntime::Single`] (RON, zenoh-runtime's syntax).
pub const SINGLE_RUNTIME: &str = "(rx: (handover: app), acc: (handover: app), tx: (handover: app), net: (handover: app), app: (worker_threads: 1))";

/// The environment variable Zenoh reads its runtime layout from.
pub const ZENOH_RUNTIME_ENV: &str = "ZENOH_RUNTIME";

/// What [`apply`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Applied {
    /// Zenoh's own layout: nothing set.
    Default,
    /// `ZENOH_RUNTIME` set to this value.
    Set(&'static str),
    /// `ZENOH_RUNTIME` was set already (this value): it wins over the flag.
    Kept(String),
}

/// Lay out Zenoh's runtimes for this process: for [`ZenohRuntime::Single`], set
/// `ZENOH_RUNTIME` to [`SINGLE_RUNTIME`] unless it is set already (the user's value wins).
/// Child processes inherit it.
///
/// Call it first thing in `main`, before any other thread exists (the environment is not
/// safe to change while another thread may read it) and before any Zenoh session opens.
pub fn apply(runtime: ZenohRuntime) -> Applied {
    if let Some(v) = std::env::var_os(ZENOH_RUNTIME_ENV) {
        return Applied::Kept(v.to_string_lossy().into_owned());
    }
    match runtime {
        ZenohRuntime::Zenoh => Applied::Default,
        ZenohRuntime::Single => {
            std::env::set_var(ZENOH_RUNTIME_ENV, SINGLE_RUNTIME);
            Applied::Set(SINGLE_RUNTIME)
        }
    }
}
