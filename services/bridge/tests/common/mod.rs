//! Shared rig of the bridge's tests: two Zenoh peers on loopback (multicast scouting off,
//! explicit endpoints), the bridge's `run` on one, fake plant/dynamics/planner publishers on
//! the other. Every await is under a timeout.

#![allow(dead_code)]

use std::path::PathBuf;
use std::time::Duration;
pub use wmra_testkit::{within, BOUND as T};

use tokio::task::JoinHandle;
use wmra_bridge::{Config, Params, RerunSink, Summary};
use wmra_bus::{free_local_ports, tcp_local, Liveness, Node, Pub, ZenohArgs};
use wmra_proto::topics::Topics;
use wmra_proto::v1;

/// A file path in a fresh temp directory, removed (with the directory) on drop.
pub struct TempFile {
    dir: PathBuf,
    path: PathBuf,
}

impl TempFile {
    pub fn new(name: &str) -> Self {
        let dir =
            std::env::temp_dir().join(format!("wmra-bridge-test-{}-{}", std::process::id(), name));
        std::fs::create_dir_all(&dir).expect("temp dir");
        Self {
            path: dir.join(name),
            dir,
        }
    }
    pub fn path(&self) -> PathBuf {
        self.path.clone()
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

pub struct Rig {
    pub bridge_session: zenoh::Session,
    pub session: zenoh::Session,
    pub topics: Topics,
    pub plant: Node,
    pub dynamics: Node,
    pub state: Pub,
    pub torque: Pub,
    pub clock: Pub,
    pub plan: Pub,
    /// Admissions for planner `default` (the bridge draws goals from them).
    pub admission: Pub,
    pub event: Pub,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
}

impl Rig {
    pub async fn new(run: &str) -> Self {
        let ports = free_local_ports(2).expect("ports");
        let a = ZenohArgs::loopback(run, vec![tcp_local(ports[0])], vec![]);
        let b = ZenohArgs::loopback(run, vec![tcp_local(ports[1])], vec![tcp_local(ports[0])]);
        let bridge_session = within("open a", a.open()).await.expect("open a");
        let session = within("open b", b.open()).await.expect("open b");
        let topics = a.topics().expect("topics");
        let plant = within("plant node", async {
            Node::join(&session, topics.clone(), "plant", "test")
                .await
                .expect("join")
                .announce()
                .await
                .expect("announce")
        })
        .await;
        let dynamics = within("dynamics node", async {
            Node::join(&session, topics.clone(), "dynamics", "test")
                .await
                .expect("join")
                .announce()
                .await
                .expect("announce")
        })
        .await;
        let state = plant.publisher(topics.record_state()).await.expect("pub");
        let clock = plant.publisher(topics.clock()).await.expect("pub");
        let torque = dynamics
            .publisher(topics.record_torque())
            .await
            .expect("pub");
        let plan = dynamics
            .publisher(topics.plan("default"))
            .await
            .expect("pub");
        let admission = plant
            .publisher(topics.admission("default"))
            .await
            .expect("pub");
        let event = plant
            .publisher(topics.event_from(wmra_proto::topics::service::PLANT))
            .await
            .expect("pub");
        Self {
            bridge_session,
            session,
            topics,
            plant,
            dynamics,
            state,
            torque,
            clock,
            plan,
            admission,
            event,
            shutdown: None,
        }
    }

    pub fn config(&self, params: Params, record: Option<PathBuf>) -> Config {
        Config {
            topics: self.topics.clone(),
            instance: "test".into(),
            model: wmra_model::chain::Chain::default(),
            params,
            record,
            mcap: None,
            rerun: RerunSink::None,
        }
    }

    /// Start the bridge and wait for its liveliness token.
    pub async fn start(
        &mut self,
        cfg: Config,
        rec: Option<rerun::RecordingStream>,
    ) -> JoinHandle<anyhow::Result<Summary>> {
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        self.shutdown = Some(tx);
        let s = self.bridge_session.clone();
        let h = tokio::spawn(async move {
            wmra_bridge::run(&s, cfg, rec, async move {
                let _ = rx.await;
            })
            .await
        });
        let mut live = Liveness::watch(&self.session, self.topics.alive_any("bridge"))
            .await
            .expect("watch");
        assert!(
            live.wait_any(T).await.expect("liveliness"),
            "bridge did not come up"
        );
        // Let the subscriptions settle on the other peer.
        tokio::time::sleep(Duration::from_millis(200)).await;
        h
    }

    pub fn shutdown(&mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
    }

    pub async fn put_state(&self, s: &v1::JointState) {
        self.state.put(s).await.expect("put state");
    }
    pub async fn put_torque(&self, c: &v1::TorqueCommand) {
        self.torque.put(c).await.expect("put torque");
    }
    pub async fn finished(&self, step: u64, t: f64) {
        self.finished_with(step, t, Vec::new()).await;
    }

    /// FINISHED at `step`, carrying the last step's torque `final_tau`.
    pub async fn finished_with(&self, step: u64, t: f64, final_tau: Vec<f64>) {
        let c = v1::ClockStatus {
            header: Some(self.plant.header()),
            mode: v1::ClockMode::Lockstep as i32,
            phase: v1::ClockPhase::Finished as i32,
            step,
            t,
            reason: "goal reached, at rest".into(),
            missed_deadlines: 0,
            success: true,
            final_tau,
        };
        self.clock.put(&c).await.expect("put clock");
    }
}

/// A state with easily written, and some awkward, numbers.
pub fn state(rig: &Rig, step: u64) -> v1::JointState {
    let k = step as f64;
    v1::JointState {
        header: Some(rig.plant.header()),
        step,
        t: k / 1000.0,
        q: vec![0.5 + k / 8.0, 0.25, 1.0, 0.125],
        qd: vec![0.0, -0.0, 1e-300, std::f64::consts::PI],
        tool: None,
        admitted_goals: vec![],
        applied_tau: Vec::new(),
        latest_goal: None,
    }
}

pub fn torque(rig: &Rig, step: u64) -> v1::TorqueCommand {
    v1::TorqueCommand {
        header: Some(rig.dynamics.header()),
        step,
        tau: vec![step as f64, 0.1 + 0.2, -1.5e-17, 9.81],
        feedforward: vec![1.0, 0.0, 0.0, 9.0],
        feedback: vec![-1.0, 0.30000000000000004, -1.5e-17, 0.81],
        q_ref: vec![0.5 + step as f64 / 8.0 + 0.01, 0.25, 1.0, 0.125],
        qd_ref: vec![0.0; 4],
        goal_id: 1,
        ..Default::default()
    }
}

/// The JSON line the bridge must write for `state`/`torque` above.
pub fn expected_line(step: u64) -> String {
    let k = step as f64;
    let q0 = 0.5 + k / 8.0;
    // Every number here is exact in binary, so Rust's and serde_json's shortest forms agree.
    format!(
        "{{\"step\":{step},\"t\":{t},\"q\":[{q0:?},0.25,1.0,0.125],\"qd\":[0.0,-0.0,1e-300,3.141592653589793],\"tau\":[{s:?},0.30000000000000004,-1.5e-17,9.81]}}",
        t = fmt_t(step),
        s = k
    )
}

fn fmt_t(step: u64) -> String {
    // k / 1000 for the small k the tests use: "0.0", "0.001", ... "0.01", ...
    let t = step as f64 / 1000.0;
    let s = format!("{t:?}");
    assert_eq!(s.parse::<f64>().expect("float").to_bits(), t.to_bits());
    s
}
