//! `wmra pki init`: a certificate authority and one certificate per identity for Zenoh's mutual
//! TLS, and the Zenoh configurations that use them — a router that refuses plain links and
//! enforces one allow-list per identity (default deny), and one client configuration per
//! identity.
//!
//! Identities are certificate common names: `wmra-router`, `wmra-plant`, `wmra-dynamics`,
//! `wmra-planner-<name>` (one per planner), `wmra-bridge`, `wmra-operator` (`wmra goal`,
//! `wmra planners`, clock control). The router's access control names subjects by these common
//! names, which Zenoh reads from the client certificate that mutual TLS has verified.
//!
//! The configuration text ([`router_config`], [`client_config`], [`acl_rules`]) is a pure
//! function of the identities and paths, so `deploy/secure/` is checked to be exactly what
//! `wmra pki init pki --host 127.0.0.1 --planner default --planner torque` writes there.

use std::fmt::Write as _;
use std::net::IpAddr;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

/// The TCP port of the router in the generated configurations.
pub const ROUTER_PORT: u16 = 7447;

/// One identity on a secured bus.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub enum Identity {
    /// The Zenoh router (`wmra router`).
    Router,
    /// The plant service.
    Plant,
    /// The dynamics service.
    Dynamics,
    /// A planner serving under this name.
    Planner(String),
    /// The bridge (recorder, Rerun).
    Bridge,
    /// A person or script sending goals and clock commands (`wmra goal`, `wmra planners`).
    Operator,
}

impl Identity {
    /// The file stem of this identity's certificate, key and configuration.
    pub fn stem(&self) -> String {
        match self {
            Identity::Router => "router".into(),
            Identity::Plant => "plant".into(),
            Identity::Dynamics => "dynamics".into(),
            Identity::Planner(n) => format!("planner-{n}"),
            Identity::Bridge => "bridge".into(),
            Identity::Operator => "operator".into(),
        }
    }
    /// The certificate's common name.
    pub fn common_name(&self) -> String {
        format!("wmra-{}", self.stem())
    }
    /// Every identity of a deployment with these planners, the router first.
    pub fn all(planners: &[String]) -> Vec<Identity> {
        let mut v = vec![Identity::Router, Identity::Plant, Identity::Dynamics];
        v.extend(planners.iter().cloned().map(Identity::Planner));
        v.extend([Identity::Bridge, Identity::Operator]);
        v
    }
    /// Every identity that joins the router as its client (all but the router).
    pub fn clients(planners: &[String]) -> Vec<Identity> {
        let mut v = Self::all(planners);
        v.retain(|i| *i != Identity::Router);
        v
    }
}

/// What one ACL rule allows: messages of `messages` in direction `flow` on `keys`, for the
/// subjects listed, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rule {
    /// The rule id (unique).
    pub id: String,
    /// Why the rule exists (written beside it in the configuration).
    pub reason: String,
    /// Zenoh message kinds.
    pub messages: Vec<&'static str>,
    /// `ingress` (into the router from the subject) or `egress` (from the router to it).
    pub flow: &'static str,
    /// Key expressions (`*` stands for the run id).
    pub keys: Vec<String>,
    /// The identities the rule applies to.
    pub subjects: Vec<Identity>,
}

/// The router's allow-list (everything else is denied).
pub fn acl_rules(planners: &[String]) -> Vec<Rule> {
    let clients = Identity::clients(planners);
    let one =
        |id: &str, reason: &str, messages: Vec<&'static str>, keys: &[&str], who: Identity| Rule {
            id: id.into(),
            reason: reason.into(),
            messages,
            flow: "ingress",
            keys: keys.iter().map(|k| k.to_string()).collect(),
            subjects: vec![who],
        };
    let mut rules = vec![
        Rule {
            id: "read".into(),
            reason: "Every authenticated identity may subscribe, query and watch liveliness: \
                     reading moves nothing, and the record, the viewer and `wmra goal` need it."
                .into(),
            messages: vec![
                "declare_subscriber",
                "query",
                "declare_liveliness_subscriber",
                "liveliness_query",
            ],
            flow: "ingress",
            keys: vec!["wmra/**".into()],
            subjects: clients.clone(),
        },
        Rule {
            id: "deliver".into(),
            reason: "The router delivers to every identity what the ingress rules let in \
                     (samples, queries to queryables, replies, declarations, tokens); what \
                     reaches the bus is decided at ingress."
                .into(),
            messages: vec![
                "put",
                "delete",
                "query",
                "reply",
                "declare_subscriber",
                "declare_queryable",
                "liveliness_token",
                "declare_liveliness_subscriber",
                "liveliness_query",
            ],
            flow: "egress",
            keys: vec!["wmra/**".into()],
            subjects: clients,
        },
        one(
            "plant",
            "Only the plant owns sim time and the arm's state: it alone publishes states \
             (and the recorder's copy), admissions of goals and the clock, serves its step \
             history (what a recorder missed), speaks as the plant on `event/plant` (goal \
             admissions, refusals, the run's end) and holds its liveliness token.",
            vec!["put", "liveliness_token", "declare_queryable", "reply"],
            &[
                "wmra/*/state",
                "wmra/*/record/state",
                "wmra/*/state/history",
                "wmra/*/admission/*",
                "wmra/*/clock",
                "wmra/*/event/plant",
                "wmra/*/alive/plant/*",
            ],
            Identity::Plant,
        ),
        one(
            "dynamics",
            "Only the dynamics service puts torques (and the recorder's copy): a torque from \
             anyone else would move the arm. Its Events go on `event/dynamics`.",
            vec!["put", "liveliness_token"],
            &[
                "wmra/*/torque",
                "wmra/*/record/torque",
                "wmra/*/event/dynamics",
                "wmra/*/alive/dynamics/*",
            ],
            Identity::Dynamics,
        ),
    ];
    for name in planners {
        let who = Identity::Planner(name.clone());
        rules.push(Rule {
            id: format!("planner-{name}"),
            reason: format!(
                "Planner {name:?} puts plans and serves its own history and description under \
                 its own name only, so it can neither impersonate another planner nor answer \
                 for it; its Events go on `event/planner`, never in another role's name."
            ),
            messages: vec!["put", "declare_queryable", "reply", "liveliness_token"],
            flow: "ingress",
            keys: vec![
                format!("wmra/*/plan/{name}"),
                format!("wmra/*/plan/history/{name}"),
                format!("wmra/*/planners/{name}"),
                format!("wmra/*/alive/planner/{name}"),
                "wmra/*/event/planner".into(),
            ],
            subjects: vec![who],
        });
    }
    rules.push(one(
        "bridge",
        "The bridge reads (rule `read`) and reports refusals on `event/bridge`; it announces \
         itself so that a plant can wait for its recorder.",
        vec!["put", "liveliness_token"],
        &["wmra/*/event/bridge", "wmra/*/alive/bridge/*"],
        Identity::Bridge,
    ));
    rules.push(one(
        "operator",
        "Only an operator sends goals and clock commands (start, pause, step, stop); its \
         Events go on `event/cli`.",
        vec!["put", "liveliness_token"],
        &[
            "wmra/*/goal",
            "wmra/*/control",
            "wmra/*/event/cli",
            "wmra/*/alive/cli/*",
        ],
        Identity::Operator,
    ));
    rules
}

/// Split `text` into lines of at most `width` characters at spaces.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split_whitespace() {
        let last = lines
            .last_mut()
            .filter(|l| l.is_empty() || l.len() + 1 + word.len() <= width);
        match last {
            Some(l) => {
                if !l.is_empty() {
                    l.push(' ');
                }
                l.push_str(word);
            }
            None => lines.push(word.to_string()),
        }
    }
    lines
}

fn json(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| format!("{s:?}"))
}

fn path_str(dir: &Path, file: &str) -> String {
    json(&dir.join(file).display().to_string())
}

/// The router's configuration: TLS only, mutual authentication, and the access control of
/// [`acl_rules`], certificates under `pki_dir`.
pub fn router_config(pki_dir: &Path, listen: &str, planners: &[String]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "// The wmra router of a secured deployment (`wmra router --config THIS`), written by\n\
         // `wmra pki init`. Mutual TLS only: a client without a certificate of this CA cannot\n\
         // connect, and plain tcp is refused (`protocols`). Access control: default deny, one\n\
         // allow-list per identity (the certificate's common name), each rule's reason beside it.\n\
         {{\n  mode: \"router\",\n  listen: {{ endpoints: [{}] }},\n  scouting: {{ multicast: {{ enabled: false }} }},",
        json(listen)
    );
    let _ = writeln!(
        s,
        "  transport: {{\n    link: {{\n      protocols: [\"tls\"],\n      tls: {{\n        \
         root_ca_certificate: {},\n        listen_certificate: {},\n        \
         listen_private_key: {},\n        enable_mtls: true,\n        \
         verify_name_on_connect: true,\n      }},\n    }},\n  }},",
        path_str(pki_dir, "ca.pem"),
        path_str(pki_dir, "router.pem"),
        path_str(pki_dir, "router-key.pem"),
    );
    let rules = acl_rules(planners);
    s.push_str("  access_control: {\n    enabled: true,\n    default_permission: \"deny\",\n    rules: [\n");
    for r in &rules {
        for line in wrap(&r.reason, 90) {
            let _ = writeln!(s, "      // {line}");
        }
        let msgs: Vec<String> = r.messages.iter().map(|m| json(m)).collect();
        let keys: Vec<String> = r.keys.iter().map(|k| json(k)).collect();
        let _ = writeln!(
            s,
            "      {{ id: {}, permission: \"allow\", flows: [\"{}\"],\n        messages: [{}],\n        key_exprs: [{}] }},",
            json(&r.id),
            r.flow,
            msgs.join(", "),
            keys.join(", ")
        );
    }
    s.push_str("    ],\n    subjects: [\n");
    for id in Identity::clients(planners) {
        let _ = writeln!(
            s,
            "      {{ id: {}, cert_common_names: [{}] }},",
            json(&id.stem()),
            json(&id.common_name())
        );
    }
    s.push_str("    ],\n    policies: [\n");
    for r in &rules {
        let subjects: Vec<String> = r.subjects.iter().map(|i| json(&i.stem())).collect();
        let _ = writeln!(
            s,
            "      {{ rules: [{}], subjects: [{}] }},",
            json(&r.id),
            subjects.join(", ")
        );
    }
    s.push_str("    ],\n  },\n");
    s.push_str(&flood_limits());
    s.push_str("}\n");
    s
}

/// Ingress rate limits per connection ([`FLOOD_LIMITS`]) as Zenoh's downsampling interceptor:
/// each key's puts from one connection closer together than 1/rate are dropped at the router
/// (logged once by the router: "Some message(s) have been dropped by the downsampling
/// interceptor").
pub const FLOOD_LIMITS: [(&str, f64, &str); 4] = [
    (
        "wmra/*/event/*",
        wmra_bus::ROUTER_EVENT_HZ,
        "Events: every node spaces its process's Events 10 ms apart (at most 100/s).",
    ),
    (
        "wmra/*/goal",
        FLOOD_GOAL_HZ,
        "Goals: a client sends one and waits for its admission; faster than this is a flood.",
    ),
    (
        "wmra/*/plan/*",
        FLOOD_GOAL_HZ,
        "Plans: a planner answers each admitted goal once.",
    ),
    (
        "wmra/*/control",
        FLOOD_GOAL_HZ,
        "Clock commands (start, pause, step, stop) from operators.",
    ),
];

/// The rate of goals (and of clock commands) per connection above which the router drops
/// them, Hz.
pub const FLOOD_GOAL_HZ: f64 = 200.0;

fn flood_limits() -> String {
    let mut s = String::new();
    s.push_str(
        "  // Flood limits per connection (Zenoh's downsampling: puts on a key closer together than\n  \
         // 1/freq are dropped at ingress). The control path (state, torque, their record copies,\n  \
         // admissions, the clock) is not limited: it runs at the lockstep's rate, and only its one\n  \
         // producer may put there (access_control).\n",
    );
    s.push_str("  downsampling: [\n    {\n      id: \"flood-limits\",\n      messages: [\"put\"],\n      flows: [\"ingress\"],\n      rules: [\n");
    for (key, hz, why) in FLOOD_LIMITS {
        let _ = writeln!(
            s,
            "        // {why}\n        {{ key_expr: {}, freq: {hz:.1} }},",
            json(key)
        );
    }
    s.push_str("      ],\n    },\n  ],\n");
    s
}

/// A client configuration for `identity`: TLS only, its own certificate, the router at
/// `connect` (override with `-e tls/HOST:PORT`).
pub fn client_config(pki_dir: &Path, identity: &Identity, connect: &str) -> String {
    let stem = identity.stem();
    format!(
        "// {cn} as a client of the secured router (`--config THIS`; `-e tls/HOST:{ROUTER_PORT}`\n\
         // overrides the router's address), written by `wmra pki init`. It proves its identity\n\
         // with its own certificate and checks the router's against the CA and the address.\n\
         {{\n  mode: \"client\",\n  connect: {{ endpoints: [{connect}] }},\n  \
         scouting: {{ multicast: {{ enabled: false }} }},\n  transport: {{\n    link: {{\n      \
         protocols: [\"tls\"],\n      tls: {{\n        root_ca_certificate: {ca},\n        \
         connect_certificate: {cert},\n        connect_private_key: {key},\n        \
         enable_mtls: true,\n        \
         verify_name_on_connect: true,\n      }},\n    }},\n  }},\n}}\n",
        cn = identity.common_name(),
        connect = json(connect),
        ca = path_str(pki_dir, "ca.pem"),
        cert = path_str(pki_dir, &format!("{stem}.pem")),
        key = path_str(pki_dir, &format!("{stem}-key.pem")),
    )
}

/// One file `wmra pki init` writes.
#[derive(Debug, Clone)]
pub struct PkiFile {
    /// File name inside the directory.
    pub name: String,
    /// Its contents.
    pub contents: String,
    /// A private key (written mode 0600).
    pub secret: bool,
}

/// What `wmra pki init` makes.
#[derive(Debug, Clone)]
pub struct PkiPlan {
    /// Names and addresses every certificate carries as subject alternative names.
    pub hosts: Vec<String>,
    /// Planner names (one identity each).
    pub planners: Vec<String>,
    /// Days the certificates are valid from now (1..=3650).
    pub days: u32,
    /// The directory the configurations refer to (as written in them).
    pub dir: PathBuf,
}

/// Errors of the plan's inputs (`--host`, `--planner`, `--days`).
fn check_plan(plan: &PkiPlan) -> anyhow::Result<()> {
    if plan.hosts.is_empty() {
        bail!("--host: give at least one name or address the router is reached at (e.g. --host 10.0.0.1)");
    }
    for h in &plan.hosts {
        let ok = h.parse::<IpAddr>().is_ok()
            || (!h.is_empty()
                && h.len() <= 253
                && h.split('.').all(|l| {
                    !l.is_empty()
                        && l.len() <= 63
                        && l.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
                }));
        if !ok {
            bail!("--host {h:?}: not an IP address or a DNS name (labels of [A-Za-z0-9-], 1..=63 characters)");
        }
    }
    if plan.planners.is_empty() {
        bail!("--planner: give at least one planner name (the default planner is `default`)");
    }
    for p in &plan.planners {
        wmra_proto::topics::validate_name(p).map_err(|_| {
            anyhow::anyhow!("--planner {p:?}: must be 1..=64 characters of [A-Za-z0-9_-]")
        })?;
    }
    if !(1..=3650).contains(&plan.days) {
        bail!("--days {}: must be 1..=3650", plan.days);
    }
    Ok(())
}

/// Generate the CA, one certificate per identity and the configurations.
pub fn generate(plan: &PkiPlan) -> anyhow::Result<Vec<PkiFile>> {
    use rcgen::{
        BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer,
        KeyPair, KeyUsagePurpose,
    };
    check_plan(plan)?;
    let now = time::OffsetDateTime::now_utc();
    let not_before = now - time::Duration::hours(1);
    let not_after = now + time::Duration::days(i64::from(plan.days));

    let ca_key = KeyPair::generate().context("generating the CA key")?;
    let mut ca_params = CertificateParams::new(Vec::<String>::new()).context("CA parameters")?;
    ca_params
        .distinguished_name
        .push(DnType::CommonName, "wmra-ca");
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca_params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    ca_params.not_before = not_before;
    ca_params.not_after = not_after;
    let ca_cert = ca_params.self_signed(&ca_key).context("signing the CA")?;
    let issuer = Issuer::new(ca_params, &ca_key);

    let mut files = vec![
        PkiFile {
            name: "ca.pem".into(),
            contents: ca_cert.pem(),
            secret: false,
        },
        PkiFile {
            name: "ca-key.pem".into(),
            contents: ca_key.serialize_pem(),
            secret: true,
        },
    ];
    let first = plan.hosts[0].clone();
    for id in Identity::all(&plan.planners) {
        let key = KeyPair::generate().with_context(|| format!("key of {}", id.common_name()))?;
        let mut params = CertificateParams::new(plan.hosts.clone())
            .with_context(|| format!("--host: parameters of {}", id.common_name()))?;
        params
            .distinguished_name
            .push(DnType::CommonName, id.common_name());
        params.key_usages = vec![
            KeyUsagePurpose::DigitalSignature,
            KeyUsagePurpose::KeyEncipherment,
        ];
        params.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        params.not_before = not_before;
        params.not_after = not_after;
        let cert = params
            .signed_by(&key, &issuer)
            .with_context(|| format!("signing {}", id.common_name()))?;
        let stem = id.stem();
        files.push(PkiFile {
            name: format!("{stem}.pem"),
            contents: cert.pem(),
            secret: false,
        });
        files.push(PkiFile {
            name: format!("{stem}-key.pem"),
            contents: key.serialize_pem(),
            secret: true,
        });
        let config = if id == Identity::Router {
            router_config(
                &plan.dir,
                &format!("tls/0.0.0.0:{ROUTER_PORT}"),
                &plan.planners,
            )
        } else {
            client_config(&plan.dir, &id, &tls_endpoint(&first, ROUTER_PORT))
        };
        files.push(PkiFile {
            name: format!("{stem}.json5"),
            contents: config,
            secret: false,
        });
    }
    Ok(files)
}

/// `tls/HOST:PORT`, with brackets round an IPv6 address.
pub fn tls_endpoint(host: &str, port: u16) -> String {
    match host.parse::<IpAddr>() {
        Ok(IpAddr::V6(_)) => format!("tls/[{host}]:{port}"),
        _ => format!("tls/{host}:{port}"),
    }
}

/// Write `files` into `dir` (created). Existing files are refused unless `force`.
pub fn write(dir: &Path, files: &[PkiFile], force: bool) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    if !force {
        if let Some(f) = files.iter().find(|f| dir.join(&f.name).exists()) {
            bail!(
                "{} exists: refusing to overwrite a PKI (pass --force to replace it)",
                dir.join(&f.name).display()
            );
        }
    }
    for f in files {
        let path = dir.join(&f.name);
        let mut opts = std::fs::OpenOptions::new();
        opts.write(true).create(true).truncate(true);
        #[cfg(unix)]
        {
            use std::os::unix::fs::OpenOptionsExt;
            opts.mode(if f.secret { 0o600 } else { 0o644 });
        }
        let mut file = opts
            .open(&path)
            .with_context(|| format!("writing {}", path.display()))?;
        std::io::Write::write_all(&mut file, f.contents.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        // --force over an older file keeps that file's mode: set it.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = if f.secret { 0o600 } else { 0o644 };
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode))
                .with_context(|| format!("setting the mode of {}", path.display()))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(dir: &str) -> PkiPlan {
        PkiPlan {
            hosts: vec!["127.0.0.1".into(), "router-a".into()],
            planners: vec!["default".into(), "torque".into()],
            days: 30,
            dir: PathBuf::from(dir),
        }
    }

    #[test]
    fn every_identity_gets_a_certificate_a_key_and_a_config() {
        let files = generate(&plan("pki")).expect("generate");
        for stem in [
            "router",
            "plant",
            "dynamics",
            "planner-default",
            "planner-torque",
            "bridge",
            "operator",
        ] {
            for suffix in [".pem", "-key.pem", ".json5"] {
                let name = format!("{stem}{suffix}");
                let f = files.iter().find(|f| f.name == name).expect(&name);
                assert_eq!(f.secret, suffix == "-key.pem", "{name}");
            }
        }
        assert!(files.iter().any(|f| f.name == "ca.pem"));
    }

    #[test]
    fn bad_inputs_name_the_flag_and_the_bound() {
        let mut p = plan("pki");
        p.hosts = vec!["not a host".into()];
        assert!(generate(&p)
            .expect_err("refused")
            .to_string()
            .contains("--host"));
        let mut p = plan("pki");
        p.planners = vec!["a/b".into()];
        assert!(generate(&p)
            .expect_err("refused")
            .to_string()
            .contains("--planner"));
        let mut p = plan("pki");
        p.days = 0;
        assert!(generate(&p)
            .expect_err("refused")
            .to_string()
            .contains("1..=3650"));
        let mut p = plan("pki");
        p.hosts.clear();
        assert!(generate(&p)
            .expect_err("refused")
            .to_string()
            .contains("--host"));
    }

    #[test]
    fn the_configs_parse_as_zenoh_configs() {
        for f in generate(&plan("/tmp/pki")).expect("generate") {
            if f.name.ends_with(".json5") {
                zenoh::Config::from_json5(&f.contents)
                    .unwrap_or_else(|e| panic!("{}: {e}\n{}", f.name, f.contents));
            }
        }
    }

    #[test]
    fn torque_is_writable_by_dynamics_alone() {
        let rules = acl_rules(&["default".into()]);
        let writers: Vec<&Rule> = rules
            .iter()
            .filter(|r| {
                r.flow == "ingress"
                    && r.messages.contains(&"put")
                    && r.keys
                        .iter()
                        .any(|k| k == "wmra/*/torque" || k == "wmra/**")
            })
            .collect();
        assert_eq!(writers.len(), 1);
        assert_eq!(writers[0].subjects, vec![Identity::Dynamics]);
    }

    #[test]
    fn ipv6_endpoints_are_bracketed() {
        assert_eq!(tls_endpoint("::1", 7447), "tls/[::1]:7447");
        assert_eq!(tls_endpoint("a.example", 7447), "tls/a.example:7447");
    }
}
