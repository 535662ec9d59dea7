//! The run as MCAP (Foxglove, Rerun's MCAP importer, ROS tools): one writer fed one record
//! [`Line`] at a time, by `wmra export` (a JSONL record after the fact) and by the bridge
//! (`--mcap`, live; [`McapFile`] runs it on a thread of its own).
//!
//! Log time = publish time = the line's sim time `t` in nanoseconds, `(t * 1e9).round()`.
//! Channels ([`topics`]), all on the chair's frame 0 (`chair`, the URDF's root link):
//! - [`topics::PLANT_STEP`]: `wmra.v1.PlantStep` (protobuf; schema: the descriptor set of
//!   `proto/wmra/v1/wmra.proto`), one per line: `state` holds the line's step, t, q, qd (its
//!   header carries the schema version only: a record keeps no source or epoch; no tool, no
//!   admitted goals, `applied_tau` empty) and `tau` the torque held from it to the next step,
//!   every number with the line's bits.
//! - [`topics::JOINT_STATES`]: ROS 2 `sensor_msgs/msg/JointState` (CDR, schema `ros2msg`), one
//!   per line: the model's joint names, position = q, velocity = qd, effort = tau, stamped
//!   with the sim time.
//! - [`topics::TF`]: `foxglove.FrameTransforms`, one per line, one transform per frame of the
//!   chain, each in its parent, named as the URDF's links: `chair` → `carriage` (frame B on
//!   the track; with a rail frame C, then `carriage` → `slider`, frame B at `z_b`) →
//!   `turntable` (frame 1) → `upper_arm` (2) → `forearm` (3) → `end_effector` (the tool). The
//!   poses are the telemetry's ([`crate::telemetry::arm_poses`]), made relative to their
//!   parents.
//! - [`topics::SCENE`]: `foxglove.SceneUpdate`, once at t = 0: the wheelchair
//!   ([`crate::scene::wheelchair`]) and the track ([`crate::scene::track_strip`]).
//! - the URDF (`wmra_model::urdf::to_urdf`) as the attachment [`URDF_ATTACHMENT`]
//!   (`application/xml`) and the metadata record [`URDF_METADATA`] (key `urdf`). A track with
//!   arcs has no URDF (its carriage moves on no URDF joint): then both are left out.
//!
//! Chunks are LZ4-compressed (zstd writes a quarter fewer bytes at about twice the writer's
//! time per line; BENCHMARKS.md, "MCAP") and close after [`CHUNK_STEPS`] lines or
//! [`CHUNK_BYTES`] of records, whichever comes first; each is written out and flushed to the
//! file as it closes, so a writer killed mid-run leaves a file readable up to its last complete
//! chunk (the summary, chunk indexes and statistics are written by [`McapRecord::finish`]).
//! A line's messages are encoded straight into the open chunk; the encode buffers and the
//! messages' structs are reused from line to line.
//!
//! Here: the channels, [`McapRecord`] (the writer) and [`export`]; the file's records are laid
//! out by module `layout`; [`McapFile`] runs the writer on a thread of its own (module `live`);
//! [`scene_update`] is the `/scene` message (module `scene`).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::Metadata;
use prost::Message as _;
use wmra_model::chain::Chain;
use wmra_proto::{foxglove as fx, v1};

use crate::recorder::Line;

mod layout;
mod live;
mod scene;

use layout::Layout;

pub use live::McapFile;
pub use scene::scene_update;

/// The channels' topics.
pub mod topics {
    /// `wmra.v1.PlantStep` (protobuf), one per line.
    pub const PLANT_STEP: &str = "/wmra/plant_step";
    /// `sensor_msgs/msg/JointState` (ROS 2 CDR), one per line.
    pub const JOINT_STATES: &str = "/joint_states";
    /// `foxglove.FrameTransforms` (protobuf), one per line.
    pub const TF: &str = "/tf";
    /// `foxglove.SceneUpdate` (protobuf), once at t = 0.
    pub const SCENE: &str = "/scene";
}

/// The attachment holding the URDF.
pub const URDF_ATTACHMENT: &str = "robot_description.urdf";
/// The metadata record holding the URDF (under the key `urdf`).
pub const URDF_METADATA: &str = "robot_description";
/// The root frame: frame 0 of the chair (the URDF's root link).
pub const ROOT_FRAME: &str = "chair";
/// Lines per chunk at most.
pub const CHUNK_STEPS: u64 = 1000;
/// Record bytes per chunk (uncompressed) at most, once a line is complete.
pub const CHUNK_BYTES: usize = 256 << 10;

/// The ROS 2 message definition of `sensor_msgs/msg/JointState` with its dependencies, as
/// the `ros2msg` schema encoding lays them out.
const JOINT_STATE_MSG: &str = "std_msgs/Header header\n\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n\n================================================================================\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\n================================================================================\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";

/// Why an MCAP file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// Writing to the file failed.
    #[error("writing {what}")]
    Write {
        /// What was being written.
        what: &'static str,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// Opening or flushing the file failed.
    #[error("{what} {path}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// A line's time is no sim time.
    #[error("the line of step {step}: t = {t} s is not a sim time (finite, >= 0, below 2^64 ns)")]
    Time {
        /// Step.
        step: u64,
        /// Its time.
        t: f64,
    },
    /// A line does not come after the one before it.
    #[error(
        "the line of step {step} (t = {t} s, {nanos} ns) does not come after the line of step \
         {last_step} ({last_nanos} ns): steps and log times must increase"
    )]
    Order {
        /// Step.
        step: u64,
        /// Its time, s.
        t: f64,
        /// Its log time, ns.
        nanos: u64,
        /// The step before it.
        last_step: u64,
        /// Its log time, ns.
        last_nanos: u64,
    },
    /// A line has another DOF count than the model.
    #[error("the line of step {step} has {got} entries per joint vector, the model has {dof} DOF")]
    Dof {
        /// Step.
        step: u64,
        /// Its entries.
        got: usize,
        /// The model's DOF count.
        dof: usize,
    },
    /// A message could not be encoded.
    #[error("encoding {what}")]
    Encode {
        /// The message.
        what: &'static str,
        /// The error.
        #[source]
        source: prost::EncodeError,
    },
    /// The writer thread stopped (after an earlier error, reported by `finish`).
    #[error("the MCAP writer thread of {0} has stopped (an earlier write failed)")]
    Stopped(PathBuf),
}

fn io(what: &'static str) -> impl FnOnce(std::io::Error) -> McapError {
    move |source| McapError::Write { what, source }
}

/// A line's sim time in nanoseconds, `(t * 1e9).round()`.
pub fn nanos(step: u64, t: f64) -> Result<u64, McapError> {
    let n = (t * 1e9).round();
    if t.is_finite() && t >= 0.0 && n < u64::MAX as f64 {
        Ok(n as u64)
    } else {
        Err(McapError::Time { step, t })
    }
}

fn timestamp(ns: u64) -> prost_types::Timestamp {
    prost_types::Timestamp {
        seconds: (ns / 1_000_000_000) as i64,
        nanos: (ns % 1_000_000_000) as i32,
    }
}

/// The frames of `/tf`, child and parent, in the order of [`crate::telemetry::arm_poses`]
/// (with a rail: frame C first).
fn frame_names(rail: bool) -> Vec<(&'static str, &'static str)> {
    let mut v = vec![(ROOT_FRAME, "carriage")];
    if rail {
        v.push(("carriage", "slider"));
    }
    let last = v[v.len() - 1].1;
    v.extend([
        (last, "turntable"),
        ("turntable", "upper_arm"),
        ("upper_arm", "forearm"),
        ("forearm", "end_effector"),
    ]);
    v
}

/// The child frames of `/tf` for `chain`, from the root outwards.
pub fn tf_frames(chain: &Chain) -> Vec<&'static str> {
    frame_names(chain.rail().is_some())
        .into_iter()
        .map(|(_, child)| child)
        .collect()
}

/// A little-endian CDR message (the ROS 2 serialization) being appended to `buf`, its
/// alignment counted from `start`, the end of its 4-byte encapsulation header.
struct Cdr<'a> {
    buf: &'a mut Vec<u8>,
    start: usize,
}

impl Cdr<'_> {
    const HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
    fn align(&mut self, n: usize) {
        while !(self.buf.len() - self.start).is_multiple_of(n) {
            self.buf.push(0);
        }
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    fn f64s(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        if !v.is_empty() {
            self.align(8);
        }
        for x in v {
            self.buf.extend_from_slice(&x.to_le_bytes());
        }
    }
}

struct Channels {
    plant_step: u16,
    joint_states: u16,
    tf: u16,
    scene: u16,
}

/// What is known at the start of a file besides the chain: the URDF is written unless the
/// chain has none.
#[derive(Debug, Clone, PartialEq)]
pub struct Opened {
    /// Why the URDF was left out (a track with arcs), if it was.
    pub urdf_skipped: Option<String>,
}

/// An MCAP file being written, one [`Line`] at a time ([`McapRecord::line`]), closed by
/// [`McapRecord::finish`].
pub struct McapRecord<W: Write> {
    w: Layout<W>,
    chain: Chain,
    joint_names: &'static [&'static str],
    ch: Channels,
    sequence: u32,
    last: Option<(u64, u64)>,
    chunk_lines: u64,
    step: v1::PlantStep,
    tf: fx::FrameTransforms,
    opened: Opened,
}

impl<W: Write> std::fmt::Debug for McapRecord<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapRecord")
            .field("sequence", &self.sequence)
            .field("last", &self.last)
            .finish_non_exhaustive()
    }
}

impl<W: Write> McapRecord<W> {
    /// Start an MCAP file on `out` for `chain`: the header, the schemas and channels, the
    /// URDF (attachment and metadata), the scene at t = 0, flushed.
    pub fn new(out: W, chain: &Chain) -> Result<Self, McapError> {
        let mut w = Layout::new(out, concat!("wmra ", env!("CARGO_PKG_VERSION")))
            .map_err(io("the MCAP header"))?;
        let step_schema = w
            .schema(
                "wmra.v1.PlantStep",
                "protobuf",
                wmra_proto::FILE_DESCRIPTOR_SET,
            )
            .map_err(io("the schema wmra.v1.PlantStep"))?;
        let js_schema = w
            .schema(
                "sensor_msgs/msg/JointState",
                "ros2msg",
                JOINT_STATE_MSG.as_bytes(),
            )
            .map_err(io("the schema sensor_msgs/msg/JointState"))?;
        let tf_schema = w
            .schema(
                "foxglove.FrameTransforms",
                "protobuf",
                fx::FRAME_TRANSFORMS_DESCRIPTOR_SET,
            )
            .map_err(io("the schema foxglove.FrameTransforms"))?;
        let scene_schema = w
            .schema(
                "foxglove.SceneUpdate",
                "protobuf",
                fx::SCENE_UPDATE_DESCRIPTOR_SET,
            )
            .map_err(io("the schema foxglove.SceneUpdate"))?;
        let ch = Channels {
            plant_step: w
                .channel(step_schema, topics::PLANT_STEP, "protobuf")
                .map_err(io("the channel /wmra/plant_step"))?,
            joint_states: w
                .channel(js_schema, topics::JOINT_STATES, "cdr")
                .map_err(io("the channel /joint_states"))?,
            tf: w
                .channel(tf_schema, topics::TF, "protobuf")
                .map_err(io("the channel /tf"))?,
            scene: w
                .channel(scene_schema, topics::SCENE, "protobuf")
                .map_err(io("the channel /scene"))?,
        };
        let urdf_skipped = match wmra_model::urdf::to_urdf(chain, None) {
            Ok(urdf) => {
                w.attach(URDF_ATTACHMENT, "application/xml", urdf.as_bytes())
                    .map_err(io("the URDF attachment"))?;
                w.metadata(&Metadata {
                    name: URDF_METADATA.to_string(),
                    metadata: BTreeMap::from([("urdf".to_string(), urdf)]),
                })
                .map_err(io("the URDF metadata"))?;
                None
            }
            Err(e) => {
                tracing::warn!("MCAP: no URDF attachment: {e}");
                Some(e.to_string())
            }
        };
        let names = frame_names(chain.rail().is_some());
        let tf = fx::FrameTransforms {
            transforms: names
                .iter()
                .map(|(parent, child)| fx::FrameTransform {
                    parent_frame_id: (*parent).to_string(),
                    child_frame_id: (*child).to_string(),
                    ..Default::default()
                })
                .collect(),
        };
        let dof = chain.dof();
        let step = v1::PlantStep {
            state: Some(v1::JointState {
                header: Some(v1::Header {
                    schema: wmra_proto::SCHEMA_VERSION,
                    ..Default::default()
                }),
                q: Vec::with_capacity(dof),
                qd: Vec::with_capacity(dof),
                ..Default::default()
            }),
            tau: Vec::with_capacity(dof),
        };
        let mut rec = Self {
            w,
            chain: chain.clone(),
            joint_names: chain.joint_names(),
            ch,
            sequence: 0,
            last: None,
            chunk_lines: 0,
            step,
            tf,
            opened: Opened { urdf_skipped },
        };
        let scene = scene_update(chain);
        rec.sequence = rec.sequence.wrapping_add(1);
        rec.w
            .message(rec.ch.scene, rec.sequence, 0, |buf| scene.encode(buf))
            .map_err(|source| McapError::Encode {
                what: "a foxglove.SceneUpdate",
                source,
            })?;
        rec.w.flush().map_err(io("flushing the MCAP file"))?;
        Ok(rec)
    }

    /// What the start of the file holds.
    pub fn opened(&self) -> &Opened {
        &self.opened
    }

    /// Write one line: its `/wmra/plant_step`, `/joint_states` and `/tf` messages. Lines must
    /// come in increasing step and log time, with the model's DOF count of entries.
    pub fn line(&mut self, l: &Line) -> Result<(), McapError> {
        let ns = nanos(l.step, l.t)?;
        if let Some((last_step, last_nanos)) = self.last {
            if l.step <= last_step || ns <= last_nanos {
                return Err(McapError::Order {
                    step: l.step,
                    t: l.t,
                    nanos: ns,
                    last_step,
                    last_nanos,
                });
            }
        }
        let dof = self.chain.dof();
        if l.dof() != dof {
            return Err(McapError::Dof {
                step: l.step,
                got: l.dof(),
                dof,
            });
        }
        self.last = Some((l.step, ns));

        if let Some(s) = self.step.state.as_mut() {
            s.step = l.step;
            s.t = l.t;
            s.q.clear();
            s.q.extend_from_slice(&l.q);
            s.qd.clear();
            s.qd.extend_from_slice(&l.qd);
        }
        self.step.tau.clear();
        self.step.tau.extend_from_slice(&l.tau);
        self.sequence = self.sequence.wrapping_add(1);
        let step = &self.step;
        self.w
            .message(self.ch.plant_step, self.sequence, ns, |buf| {
                step.encode(buf)
            })
            .map_err(|source| McapError::Encode {
                what: "a wmra.v1.PlantStep",
                source,
            })?;

        self.sequence = self.sequence.wrapping_add(1);
        let names = self.joint_names;
        self.w
            .message(self.ch.joint_states, self.sequence, ns, |buf| {
                buf.extend_from_slice(&Cdr::HEADER);
                let start = buf.len();
                let mut c = Cdr { buf, start };
                c.u32((ns / 1_000_000_000) as u32);
                c.u32((ns % 1_000_000_000) as u32);
                c.string("");
                c.u32(names.len() as u32);
                for n in names {
                    c.string(n);
                }
                c.f64s(&l.q);
                c.f64s(&l.qd);
                c.f64s(&l.tau);
                Ok::<(), std::convert::Infallible>(())
            })
            .map_err(|e| match e {})?;

        let (frames, rail) = crate::telemetry::arm_poses(&self.chain, &l.q.to_vector5());
        let stamp = timestamp(ns);
        let mut parent: Option<nalgebra::Isometry3<f64>> = None;
        for (tr, pose) in self
            .tf
            .transforms
            .iter_mut()
            .zip(rail.iter().chain(frames.iter()))
        {
            let rel = match parent {
                None => *pose,
                Some(p) => p.inverse() * pose,
            };
            parent = Some(*pose);
            let t = rel.translation.vector;
            let q = rel.rotation.coords; // (x, y, z, w)
            tr.timestamp = Some(stamp);
            tr.translation = Some(fx::Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            });
            tr.rotation = Some(fx::Quaternion {
                x: q.x,
                y: q.y,
                z: q.z,
                w: q.w,
            });
        }
        self.sequence = self.sequence.wrapping_add(1);
        let tf = &self.tf;
        self.w
            .message(self.ch.tf, self.sequence, ns, |buf| tf.encode(buf))
            .map_err(|source| McapError::Encode {
                what: "a foxglove.FrameTransforms",
                source,
            })?;

        self.chunk_lines += 1;
        if self.chunk_lines >= CHUNK_STEPS || self.w.chunk_len() >= CHUNK_BYTES {
            self.w.close_chunk().map_err(io("closing an MCAP chunk"))?;
            self.chunk_lines = 0;
        }
        Ok(())
    }

    /// Close the last chunk and write the summary (schemas, channels, statistics, chunk,
    /// attachment and metadata indexes) and the footer; flushed.
    pub fn finish(self) -> Result<W, McapError> {
        self.w.finish().map_err(io("the MCAP summary"))
    }
}

/// Create (truncate) the MCAP file `path` for `chain` and write its start
/// ([`McapRecord::new`]), buffered.
pub(crate) fn create(path: &Path, chain: &Chain) -> Result<McapRecord<BufWriter<File>>, McapError> {
    let file = File::create(path).map_err(|source| McapError::Io {
        what: "creating",
        path: path.to_path_buf(),
        source,
    })?;
    McapRecord::new(BufWriter::with_capacity(1 << 16, file), chain)
}

/// Write a whole record to `path` as MCAP for `chain`.
pub fn export(lines: &[Line], chain: &Chain, path: &Path) -> Result<Opened, McapError> {
    let mut rec = create(path, chain)?;
    for l in lines {
        rec.line(l)?;
    }
    let opened = rec.opened().clone();
    let out = rec.finish()?;
    out.get_ref().sync_data().map_err(|source| McapError::Io {
        what: "syncing",
        path: path.to_path_buf(),
        source,
    })?;
    Ok(opened)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::joints::Joints;

    fn line(k: u64) -> Line {
        let v = Joints::from_slice(&[0.1, 0.2, 0.3, 0.0]).expect("4 entries");
        Line {
            step: k,
            t: k as f64 * 0.001,
            q: v,
            qd: v,
            tau: v,
        }
    }

    #[test]
    fn each_line_is_three_messages_on_sim_time_and_order_is_enforced() {
        let chain = Chain::default();
        let mut rec = McapRecord::new(std::io::Cursor::new(Vec::new()), &chain).expect("start");
        for k in 0..5 {
            rec.line(&line(k)).expect("line");
        }
        let e = rec.line(&line(3)).expect_err("out of order");
        assert!(
            e.to_string()
                .contains("the line of step 3 (t = 0.003 s, 3000000 ns) does not come after the line of step 4"),
            "{e}"
        );
        let mut five = line(5);
        five.q = Joints::from_slice(&[0.0; 5]).expect("5 entries");
        let e = rec.line(&five).expect_err("dof");
        assert!(e
            .to_string()
            .contains("has 5 entries per joint vector, the model has 4 DOF"));
        let bytes = rec.finish().expect("finish").into_inner();
        let mut per_topic = BTreeMap::<String, Vec<u64>>::new();
        for m in mcap::MessageStream::new(&bytes).expect("stream") {
            let m = m.expect("message");
            assert_eq!(m.log_time, m.publish_time);
            per_topic
                .entry(m.channel.topic.clone())
                .or_default()
                .push(m.log_time);
        }
        let steps: Vec<u64> = (0..5).map(|k| k * 1_000_000).collect();
        assert_eq!(per_topic[topics::PLANT_STEP], steps);
        assert_eq!(per_topic[topics::JOINT_STATES], steps);
        assert_eq!(per_topic[topics::TF], steps);
        assert_eq!(per_topic[topics::SCENE], vec![0]);
    }

    #[test]
    fn sim_time_rounds_to_nanoseconds_and_refuses_what_is_no_time() {
        assert_eq!(nanos(3, 0.003).expect("t"), 3_000_000);
        assert_eq!(nanos(1, 1.5e-9).expect("t"), 2);
        assert!(nanos(0, -1.0).is_err());
        assert!(nanos(0, f64::NAN).is_err());
        assert!(nanos(0, 1e11).is_err());
    }
}
