//! The second planner, `wmra-planner-torque`, as its own process: it holds the token
//! `alive/planner/torque`, describes itself on `planners/torque`, and answers an Admission with
//! a plan timed by the effort limits (`info.timing = "torque_limits"`).

use std::process::{Command, Stdio};
use std::time::Duration;

use wmra_bus::{free_local_ports, tcp_local, Liveness, Node, Sub, ZenohArgs};
use wmra_model::chain::Chain;
use wmra_model::Vector5;
use wmra_proto::check::to_vec3;
use wmra_proto::v1;

const T: Duration = Duration::from_secs(30);

struct Child(std::process::Child);
impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_torque_planner_binary_answers_with_torque_limited_timing() {
    let ports = free_local_ports(2).expect("ports");
    let run = "torque-bin";
    let _child = Child(
        Command::new(env!("CARGO_BIN_EXE_wmra-planner-torque"))
            .args(["--run", run, "--no-multicast-scouting", "--mode", "peer"])
            .args(["-l", &tcp_local(ports[0])])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn wmra-planner-torque"),
    );
    let z = ZenohArgs::loopback(run, vec![tcp_local(ports[1])], vec![tcp_local(ports[0])]);
    let s = z.open().await.expect("open");
    let topics = z.topics().expect("topics");
    let b = Node::join(&s, topics.clone(), "plant", "test")
        .await
        .expect("join");
    let plans: Sub<v1::PlanResult> = b.subscriber(topics.plan_all()).await.expect("sub");
    let node = b.announce().await.expect("announce");
    let admissions = node
        .publisher(topics.admission("torque"))
        .await
        .expect("pub");
    let mut live = Liveness::watch(&s, topics.alive("planner", "torque"))
        .await
        .expect("watch");
    assert!(
        live.wait_any(T).await.expect("live"),
        "token alive/planner/torque"
    );
    tokio::time::sleep(Duration::from_millis(200)).await;

    // It describes itself.
    let replies = s
        .get(topics.planner_info("torque"))
        .timeout(T)
        .await
        .expect("get");
    let reply = tokio::time::timeout(T, replies.recv_async())
        .await
        .expect("in time")
        .expect("a reply");
    let info: v1::PlannerInfo =
        wmra_proto::decode(&reply.result().expect("ok").payload().to_bytes()).expect("decodes");
    assert_eq!(info.name, "torque");
    assert!(
        info.description.contains("effort limits"),
        "{}",
        info.description
    );

    let m = Chain::default();
    let p = m.tool_position(&Vector5::new(2.2, 0.9, 0.5, 0.0, 0.0));
    let a = v1::Admission {
        header: Some(wmra_proto::header_in("plant/test", 5)),
        step: 0,
        t: 0.0,
        q: vec![
            std::f64::consts::FRAC_PI_2,
            std::f64::consts::FRAC_PI_4,
            std::f64::consts::FRAC_PI_2,
            0.0,
        ],
        qd: vec![0.0; 4],
        goal: Some(v1::Goal {
            header: Some(wmra_proto::header("cli/test")),
            id: 9,
            target: Some(to_vec3([p.x, p.y, p.z])),
            planner: "torque".into(),
            ..Default::default()
        }),
    };
    admissions.put(&a).await.expect("put");
    let r = tokio::time::timeout(T, node.recv(&plans))
        .await
        .expect("a plan in time")
        .expect("open");
    assert_eq!(r.goal_id, 9);
    let h = r.header.as_ref().expect("header");
    assert_eq!((h.source.as_str(), h.epoch), ("planner/torque", 5));
    let info = r.info.expect("plan info");
    assert_eq!(info.timing, "torque_limits");
    assert_eq!(info.peak_effort_ratio.len(), 4);
    assert!(matches!(
        r.outcome,
        Some(v1::plan_result::Outcome::Trajectory(_))
    ));
}
