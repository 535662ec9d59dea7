//! `wmra-proto`: the contract between wmra services — the messages they exchange over Zenoh,
//! the one table of key expressions, and the one definition of a valid message.
//!
//! - [`v1`]: the prost types generated from `proto/wmra/v1/wmra.proto` (Goal, Admission,
//!   PlanResult, JointState, TorqueCommand, Event, ClockStatus, ClockControl).
//! - [`topics`]: every key expression, namespaced by a run id. No service writes a key string
//!   of its own.
//! - [`valid`]: the validator of each message (what every receiver checks, returning plain
//!   vectors; a PlanResult's trajectory is checked by `wmra-wire`), the default planner name and [`valid::effective_planner`].
//! - [`check`]: the field checks the validators are made of (vector lengths, finiteness,
//!   goal bounds), with errors naming the field and the bound.
//! - [`foxglove`]: the Foxglove schemas the MCAP output writes (`proto/foxglove`, the upstream
//!   field numbers), and the serialized descriptor sets of the MCAP schemas
//!   ([`FILE_DESCRIPTOR_SET`], [`foxglove::FRAME_TRANSFORMS_DESCRIPTOR_SET`],
//!   [`foxglove::SCENE_UPDATE_DESCRIPTOR_SET`]).
//!
//! [`decode`] checks the schema version; the validators check the fields.

/// Generated message types (package `wmra.v1`).
#[allow(
    missing_docs,
    clippy::all,
    clippy::pedantic,
    missing_debug_implementations
)]
pub mod v1 {
    include!(concat!(env!("OUT_DIR"), "/wmra.v1.rs"));
}

/// The serialized `FileDescriptorSet` of `proto/wmra/v1/wmra.proto` (no source info): the
/// schema data of a `wmra.v1.*` protobuf channel in MCAP.
pub const FILE_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/wmra.fds"));

/// The Foxglove schemas (package `foxglove`) that the MCAP output writes: the subset of the
/// upstream messages in `proto/foxglove`, with their field numbers.
#[allow(
    missing_docs,
    clippy::all,
    clippy::pedantic,
    missing_debug_implementations
)]
pub mod foxglove {
    include!(concat!(env!("OUT_DIR"), "/foxglove.rs"));

    /// The serialized `FileDescriptorSet` of `foxglove.FrameTransforms` (its file and imports,
    /// `google/protobuf/timestamp.proto` among them).
    pub const FRAME_TRANSFORMS_DESCRIPTOR_SET: &[u8] =
        include_bytes!(concat!(env!("OUT_DIR"), "/foxglove_frame_transforms.fds"));
    /// The serialized `FileDescriptorSet` of `foxglove.SceneUpdate` (its file and imports).
    pub const SCENE_UPDATE_DESCRIPTOR_SET: &[u8] =
        include_bytes!(concat!(env!("OUT_DIR"), "/foxglove_scene_update.fds"));
}

pub mod check;
pub mod topics;
pub mod valid;

/// The schema version this build speaks; every message's `Header.schema` must equal it.
/// 2: one-way goal flow (Admission), run epochs, goal status on TorqueCommand.
pub const SCHEMA_VERSION: u32 = 2;

/// A header for a message published by `source` outside any run (epoch 0).
pub fn header(source: &str) -> v1::Header {
    header_in(source, 0)
}

/// A header for a message published by `source` in run generation `epoch`.
pub fn header_in(source: &str, epoch: u64) -> v1::Header {
    v1::Header {
        schema: SCHEMA_VERSION,
        source: source.to_string(),
        epoch,
    }
}

/// The epoch of a message's header (0 when absent).
pub fn epoch_of<T: Headed>(msg: &T) -> u64 {
    msg.header().map_or(0, |h| h.epoch)
}

/// Messages that carry a [`v1::Header`].
pub trait Headed: prost::Message + Default {
    /// Name used in errors and logs, e.g. `JointState`.
    const NAME: &'static str;
    /// The one service role that produces it ([`topics::service`]): its `header.source` must
    /// be `"<role>/<instance>"` ([`decode`] refuses any other). `None`: any client may send it
    /// (goals, clock controls, Events).
    const SENDER: Option<&'static str>;
    /// What the last chunk of the key it is put on names of its sender: its instance
    /// (`plan/<name>`, `plan/history/<name>`, `planners/<name>`) or its role
    /// (`event/<role>`); [`check_key_sender`] holds the source to it.
    const KEY_NAMES: KeyNames;
    /// The header, if present.
    fn header(&self) -> Option<&v1::Header>;
}

/// What the last chunk of a message's key names of its sender ([`Headed::KEY_NAMES`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyNames {
    /// Nothing: the key is the topic's alone.
    Nothing,
    /// The sender's instance: `header.source` is `"<SENDER>/<chunk>"`.
    Instance,
    /// The sender's role: `header.source` is `"<chunk>/<instance>"`.
    Role,
}

macro_rules! headed {
    ($($t:ident => $sender:expr, $keyed:expr);* $(;)?) => {$(
        impl Headed for v1::$t {
            const NAME: &'static str = stringify!($t);
            const SENDER: Option<&'static str> = $sender;
            const KEY_NAMES: KeyNames = $keyed;
            fn header(&self) -> Option<&v1::Header> {
                self.header.as_ref()
            }
        }
    )*};
}
// The producer of each message: the topic table of ARCHITECTURE.md.
headed!(
    Goal => None, KeyNames::Nothing;
    Admission => Some(topics::service::PLANT), KeyNames::Nothing;
    PlanResult => Some(topics::service::PLANNER), KeyNames::Instance;
    JointState => Some(topics::service::PLANT), KeyNames::Nothing;
    TorqueCommand => Some(topics::service::DYNAMICS), KeyNames::Nothing;
    Event => None, KeyNames::Role;
    ClockStatus => Some(topics::service::PLANT), KeyNames::Nothing;
    ClockControl => None, KeyNames::Nothing;
    PlannerInfo => Some(topics::service::PLANNER), KeyNames::Instance;
    StateHistory => Some(topics::service::PLANT), KeyNames::Nothing;
);

/// For a message whose key names its sender ([`Headed::KEY_NAMES`]): refuse one whose
/// `header.source` is not `"<role>/<last chunk of key>"` (a planner speaks only on its own
/// key) or, for an Event, not `"<last chunk of key>/<instance>"` (each role puts its Events
/// on `event/<role>`). So a router's per-key access rule is a rule on who speaks for whom.
pub fn check_key_sender<T: Headed>(key: &str, msg: &T) -> Result<(), DecodeError> {
    let name = key.rsplit('/').next().unwrap_or_default();
    let from = msg.header().map(|h| h.source.as_str()).unwrap_or_default();
    let (ok, expected) = match (T::KEY_NAMES, T::SENDER) {
        (KeyNames::Instance, Some(role)) => {
            let expected = format!("{role}/{name}");
            (from == expected, expected)
        }
        (KeyNames::Role, _) => (sent_by(from, name), format!("{name}/<instance>")),
        _ => return Ok(()),
    };
    if ok {
        Ok(())
    } else {
        Err(DecodeError::KeySender {
            message: T::NAME,
            key: key.to_string(),
            from: from.to_string(),
            expected,
        })
    }
}

/// True when `source` is `"<role>/<instance>"` with a valid instance name.
pub fn sent_by(source: &str, role: &str) -> bool {
    instance_of(source, role).is_some()
}

/// The instance of a `"<role>/<instance>"` source (a valid name), if `source` is one of `role`.
pub fn instance_of<'a>(source: &'a str, role: &str) -> Option<&'a str> {
    source
        .strip_prefix(role)
        .and_then(|rest| rest.strip_prefix('/'))
        .filter(|name| topics::validate_name(name).is_ok())
}

/// Why a received payload was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The bytes are not a valid protobuf encoding of the expected message.
    #[error("{message}: not a valid protobuf encoding: {detail}")]
    Malformed {
        /// Expected message type.
        message: &'static str,
        /// prost's error text.
        detail: String,
    },
    /// The message has no header.
    #[error("{message}.header is missing (schema {expected} expected)")]
    MissingHeader {
        /// Message type.
        message: &'static str,
        /// The schema this build speaks.
        expected: u32,
    },
    /// The header's schema version is not ours.
    #[error("{message}.header.schema = {got}, this build speaks schema {expected}")]
    Schema {
        /// Message type.
        message: &'static str,
        /// Version received.
        got: u32,
        /// The schema this build speaks.
        expected: u32,
    },
    /// The header's source is not the service that produces this message.
    #[error("{message}.header.source = {from:?}: only the {role} service sends {message} (\"{role}/<instance>\" expected)")]
    Sender {
        /// Message type.
        message: &'static str,
        /// The source received.
        from: String,
        /// The role that produces it.
        role: &'static str,
    },
    /// The message was put on another sender's key.
    #[error("{message} on {key}: header.source = {from:?}, only {expected:?} puts on this key")]
    KeySender {
        /// Message type.
        message: &'static str,
        /// The key it came on.
        key: String,
        /// The source received.
        from: String,
        /// The one sender of this key.
        expected: String,
    },
    /// The message was put on a wildcard key expression (e.g. `wmra/**`), which Zenoh delivers
    /// to every subscriber it matches; wmra producers put on concrete keys only.
    #[error("{message} put on the wildcard key {key:?}: only concrete keys are accepted")]
    WildcardKey {
        /// Message type.
        message: &'static str,
        /// The key it was put on.
        key: String,
    },
}

impl DecodeError {
    /// A short machine-readable code for Events.
    pub fn code(&self) -> &'static str {
        match self {
            DecodeError::Malformed { .. } => "decode_error",
            DecodeError::MissingHeader { .. } | DecodeError::Schema { .. } => "schema_mismatch",
            DecodeError::WildcardKey { .. } => "wildcard_key",
            DecodeError::Sender { .. } | DecodeError::KeySender { .. } => "foreign_source",
        }
    }
}

/// Decode `bytes` as `T` and check its schema version and its sender ([`Headed::SENDER`]).
pub fn decode<T: Headed>(bytes: &[u8]) -> Result<T, DecodeError> {
    let msg = T::decode(bytes).map_err(|e| DecodeError::Malformed {
        message: T::NAME,
        detail: e.to_string(),
    })?;
    match msg.header() {
        None => Err(DecodeError::MissingHeader {
            message: T::NAME,
            expected: SCHEMA_VERSION,
        }),
        Some(h) if h.schema != SCHEMA_VERSION => Err(DecodeError::Schema {
            message: T::NAME,
            got: h.schema,
            expected: SCHEMA_VERSION,
        }),
        Some(h) => match T::SENDER {
            Some(role) if !sent_by(&h.source, role) => Err(DecodeError::Sender {
                message: T::NAME,
                from: h.source.clone(),
                role,
            }),
            _ => Ok(msg),
        },
    }
}

/// Encode a message to bytes.
pub fn encode<T: prost::Message>(msg: &T) -> Vec<u8> {
    msg.encode_to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roundtrip_and_schema_check() {
        let s = v1::JointState {
            header: Some(header("plant/main")),
            step: 7,
            t: 0.007,
            q: vec![0.1, 0.2, 0.3, 0.4],
            qd: vec![0.0; 4],
            tool: None,
            admitted_goals: vec![],
            applied_tau: Vec::new(),
            latest_goal: None,
        };
        let back: v1::JointState = decode(&encode(&s)).expect("decodes");
        assert_eq!(back, s);

        let mut wrong = s.clone();
        wrong.header = Some(v1::Header {
            schema: 99,
            source: "x".into(),
            epoch: 0,
        });
        let err = decode::<v1::JointState>(&encode(&wrong)).expect_err("schema refused");
        assert_eq!(err.code(), "schema_mismatch");
        assert!(err.to_string().contains("schema = 99"), "{err}");

        let mut none = s;
        none.header = None;
        assert!(matches!(
            decode::<v1::JointState>(&encode(&none)),
            Err(DecodeError::MissingHeader { .. })
        ));
    }

    #[test]
    fn a_message_from_another_role_is_refused_naming_the_source() {
        let state = |source: &str| v1::JointState {
            header: Some(header_in(source, 3)),
            step: 1,
            q: vec![0.0; 4],
            qd: vec![0.0; 4],
            ..Default::default()
        };
        for bad in [
            "planner/default",
            "plant",
            "plant/",
            "plant/a b",
            "plantx/main",
            "",
        ] {
            let err = decode::<v1::JointState>(&encode(&state(bad))).expect_err(bad);
            assert_eq!(err.code(), "foreign_source", "{bad}");
            let text = err.to_string();
            assert!(
                text.contains("JointState.header.source") && text.contains("plant/<instance>"),
                "{text}"
            );
        }
        assert!(decode::<v1::JointState>(&encode(&state("plant/main"))).is_ok());
        // A PlanResult only from a planner, a TorqueCommand only from the dynamics service.
        let plan = |source: &str| v1::PlanResult {
            header: Some(header_in(source, 3)),
            goal_id: 1,
            ..Default::default()
        };
        assert!(decode::<v1::PlanResult>(&encode(&plan("planner/torque"))).is_ok());
        assert_eq!(
            decode::<v1::PlanResult>(&encode(&plan("dynamics/main")))
                .map(|_| ())
                .map_err(|e| e.code()),
            Err("foreign_source")
        );
        let cmd = v1::TorqueCommand {
            header: Some(header_in("planner/default", 3)),
            ..Default::default()
        };
        assert_eq!(
            decode::<v1::TorqueCommand>(&encode(&cmd))
                .map(|_| ())
                .map_err(|e| e.code()),
            Err("foreign_source")
        );
        // Goals come from any client.
        let goal = v1::Goal {
            header: Some(header("anyone")),
            id: 1,
            ..Default::default()
        };
        assert!(decode::<v1::Goal>(&encode(&goal)).is_ok());
    }

    #[test]
    fn a_key_holds_its_sender_an_event_to_its_role_a_plan_to_its_planner() {
        let event = |source: &str| v1::Event {
            header: Some(header_in(source, 3)),
            code: "goal_refused".into(),
            ..Default::default()
        };
        assert!(check_key_sender("wmra/r/event/plant", &event("plant/main")).is_ok());
        assert!(check_key_sender("wmra/r/event/planner", &event("planner/torque")).is_ok());
        for (key, source) in [
            // Another role's words on one's own key, and one's own on another's.
            ("wmra/r/event/planner", "plant/main"),
            ("wmra/r/event/plant", "planner/torque"),
            // No instance, a bad instance, no header.
            ("wmra/r/event/plant", "plant"),
            ("wmra/r/event/plant", "plant/a*b"),
            ("wmra/r/event/plant", ""),
        ] {
            let e = check_key_sender(key, &event(source)).expect_err(source);
            assert_eq!(e.code(), "foreign_source");
            assert!(e.to_string().contains(key), "{e}");
        }
        let plan = |source: &str| v1::PlanResult {
            header: Some(header_in(source, 3)),
            ..Default::default()
        };
        assert!(check_key_sender("wmra/r/plan/torque", &plan("planner/torque")).is_ok());
        assert!(check_key_sender("wmra/r/plan/default", &plan("planner/torque")).is_err());
        // Keys that name nobody.
        let goal = v1::Goal {
            header: Some(header_in("cli/x", 1)),
            ..Default::default()
        };
        assert!(check_key_sender("wmra/r/goal", &goal).is_ok());
    }

    #[test]
    fn garbage_is_refused_not_panicking() {
        for bytes in [&b"\xff\xff\xff\xff"[..], b"hello world", &[0x0a, 0x80]] {
            let r = decode::<v1::Goal>(bytes);
            assert!(r.is_err(), "{bytes:?}");
        }
    }
}
