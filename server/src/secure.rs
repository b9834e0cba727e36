//! The secure profile of docs/design.md §8.3: the server is the experiment's Zenoh router,
//! requires a user name and password of every node that connects, and an access-control list lets
//! agent k (user `robot_<k>`) publish only its own `cmd_vel` and telemetry and read only its own
//! observations, the server's status and token: never another robot's keys, nor `<arena>/truth`.
//! The no-communication rule of the experiment is then enforced by the transport, not by trust.
//!
//! `arena serve --secure CREDENTIALS --tls DIR [--mtls]` where CREDENTIALS holds one
//! `user:password` per line with a `robot_<k>` for every robot, and DIR the server's TLS
//! certificate and key and the authority that signed the clients' ([`crate::certs`]). Every link
//! is Zenoh's TLS transport (the server listens on `tls/…` endpoints only): agents verify the
//! server's certificate against the authority, and with `--mtls` the server verifies theirs and
//! the access-control list requires, besides the password of `robot_<k>`, a client certificate
//! whose common name is `robot_<k>`. Agents connect in client mode with their credentials, e.g.
//! `--zenoh-config DIR/robot_0.json5` as made by `arena certs`.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use arena_protocol::keys;
use serde_json::{json, Value};

/// The user name of robot `robot`'s agent.
pub fn robot_user(robot: usize) -> String {
    format!("robot_{robot}")
}

/// Reads the user names of a `user:password` file, refusing a malformed one.
fn users(credentials: &Path) -> Result<BTreeSet<String>> {
    let text = std::fs::read_to_string(credentials)
        .with_context(|| format!("cannot read credentials {}", credentials.display()))?;
    let mut users = BTreeSet::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        match line.split_once(':') {
            Some((user, password)) if !user.is_empty() && !password.is_empty() => {
                users.insert(user.to_string());
            }
            _ => bail!(
                "{} line {}: expected user:password",
                credentials.display(),
                n + 1
            ),
        }
    }
    Ok(users)
}

/// The TLS side of the secure profile.
#[derive(Clone, Debug)]
pub struct Tls {
    /// The directory with the server's certificate and key and the authority's certificate
    /// ([`crate::certs::CA_CERT`], [`crate::certs::SERVER_CERT`], [`crate::certs::SERVER_KEY`]);
    /// under mutual TLS also the viewer's ([`crate::certs::client_cert`]).
    pub dir: PathBuf,
    /// Mutual TLS: every client shows a certificate signed by the authority, and its common name
    /// is its identity in the access-control list (with its user name).
    pub mutual: bool,
}

impl Tls {
    fn file(&self, path: PathBuf) -> Result<String> {
        let path = path
            .canonicalize()
            .with_context(|| format!("TLS directory: cannot find {}", path.display()))?;
        Ok(json!(path.display().to_string()).to_string())
    }

    /// The server's `--cfg` items: its certificate and key, the authority, mutual TLS or not.
    fn server_cfg(&self) -> Result<Vec<String>> {
        use crate::certs::{CA_CERT, SERVER_CERT, SERVER_KEY};
        Ok(vec![
            format!(
                "transport/link/tls/root_ca_certificate:{}",
                self.file(self.dir.join(CA_CERT))?
            ),
            format!(
                "transport/link/tls/listen_certificate:{}",
                self.file(self.dir.join(SERVER_CERT))?
            ),
            format!(
                "transport/link/tls/listen_private_key:{}",
                self.file(self.dir.join(SERVER_KEY))?
            ),
            format!("transport/link/tls/enable_mtls:{}", self.mutual),
        ])
    }

    /// The `--cfg` items of `user`'s client session: the authority to verify the server by and,
    /// under mutual TLS, `user`'s certificate and key from the directory.
    pub fn client_cfg(&self, user: &str) -> Result<Vec<String>> {
        use crate::certs::{client_cert, client_key, CA_CERT};
        let mut cfg = vec![format!(
            "transport/link/tls/root_ca_certificate:{}",
            self.file(self.dir.join(CA_CERT))?
        )];
        if self.mutual {
            cfg.extend([
                "transport/link/tls/enable_mtls:true".to_string(),
                format!(
                    "transport/link/tls/connect_certificate:{}",
                    self.file(client_cert(&self.dir, user))?
                ),
                format!(
                    "transport/link/tls/connect_private_key:{}",
                    self.file(client_key(&self.dir, user))?
                ),
            ]);
        }
        Ok(cfg)
    }
}

/// Fails unless every endpoint of `listen` is a TLS one (`tls/HOST:PORT`) and there is one:
/// under the secure profile no node may reach the router unencrypted.
pub fn check_tls_listen(listen: &[String]) -> Result<()> {
    if listen.is_empty() {
        bail!("the secure profile needs --listen tls/HOST:PORT (its router's TLS endpoint)");
    }
    if let Some(plain) = listen.iter().find(|e| !e.starts_with("tls/")) {
        bail!("the secure profile listens on TLS endpoints only (tls/HOST:PORT), not {plain}");
    }
    Ok(())
}

/// The access-control list for `robot_count` robots under `prefix` (deny by default). With
/// `mutual` (mutual TLS) each subject is a user name *and* the common name of the client's
/// certificate: both must be `robot_<k>` (or `viewer`).
pub fn access_control(prefix: &str, robot_count: usize, mutual: bool) -> Value {
    let subject = |user: &str| {
        if mutual {
            json!({ "id": user, "usernames": [user], "cert_common_names": [user] })
        } else {
            json!({ "id": user, "usernames": [user] })
        }
    };
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for k in 0..robot_count {
        let user = robot_user(k);
        let id = |what: &str| format!("{user} {what}");
        // What agent k sends to the router.
        rules.push(json!({
            "id": id("sends"),
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["put"],
            "key_exprs": [keys::cmd_vel(prefix, k), keys::telemetry(prefix, k)],
        }));
        rules.push(json!({
            "id": id("subscribes"),
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["declare_subscriber"],
            "key_exprs": [keys::obs(prefix, k), keys::status(prefix)],
        }));
        rules.push(json!({
            "id": id("is alive"),
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["liveliness_token"],
            "key_exprs": [keys::agent_token(prefix, k)],
        }));
        // Agent k may watch the server's token, never declare one of that name itself.
        rules.push(json!({
            "id": id("watches the server"),
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["declare_liveliness_subscriber", "liveliness_query"],
            "key_exprs": [keys::server_token(prefix)],
        }));
        rules.push(json!({
            "id": id("sees the server"),
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["liveliness_token", "reply"],
            "key_exprs": [keys::server_token(prefix)],
        }));
        // What the router forwards to agent k.
        rules.push(json!({
            "id": id("receives"),
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["put"],
            "key_exprs": [keys::obs(prefix, k), keys::status(prefix)],
        }));
        // The server subscribes to every robot's commands with one wildcard; a client that does
        // not learn of it would not even send its commands. Knowing that the server listens
        // tells agent k nothing about the other robots, and its puts stay confined above.
        rules.push(json!({
            "id": id("learns who listens"),
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["declare_subscriber"],
            "key_exprs": [keys::cmd_vel_all(prefix), keys::telemetry_all(prefix)],
        }));
        subjects.push(subject(&user));
        policies.push(json!({
            "rules": [id("sends"), id("subscribes"), id("is alive"), id("watches the server"),
                      id("sees the server"), id("receives"), id("learns who listens")],
            "subjects": [user],
        }));
    }
    // The viewer reads what watchers may: the truth (with its observation copies), the status
    // and the telemetry. It sends nothing.
    let viewer_reads = json!([
        keys::truth(prefix),
        keys::truth_obs_all(prefix),
        keys::status(prefix),
        keys::telemetry_all(prefix),
    ]);
    rules.push(json!({
        "id": "viewer subscribes",
        "permission": "allow",
        "flows": ["ingress"],
        "messages": ["declare_subscriber"],
        "key_exprs": viewer_reads,
    }));
    rules.push(json!({
        "id": "viewer receives",
        "permission": "allow",
        "flows": ["egress"],
        "messages": ["put"],
        "key_exprs": viewer_reads,
    }));
    subjects.push(subject(VIEWER_USER));
    policies.push(json!({
        "rules": ["viewer subscribes", "viewer receives"],
        "subjects": [VIEWER_USER],
    }));
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// The user name of the viewer (`arena view`): it may read the truth, the status and the
/// telemetry, and nothing else.
pub const VIEWER_USER: &str = "viewer";

/// The `--cfg KEY:VALUE` items of a viewer's session under the secure profile: client mode,
/// the `viewer` user's credentials from `credentials`, which must have a `viewer` line, and
/// its TLS items ([`Tls::client_cfg`]).
pub fn viewer_cfg(credentials: &Path, tls: &Tls) -> Result<Vec<String>> {
    let text = std::fs::read_to_string(credentials)
        .with_context(|| format!("cannot read credentials {}", credentials.display()))?;
    users(credentials)?;
    let password = text
        .lines()
        .filter_map(|line| line.trim().split_once(':'))
        .find(|(user, _)| *user == VIEWER_USER)
        .map(|(_, password)| password.to_string())
        .with_context(|| {
            format!(
                "{} has no `{VIEWER_USER}:password` line: the viewer needs its own credentials",
                credentials.display()
            )
        })?;
    let mut cfg = vec![
        "mode:\"client\"".to_string(),
        format!("transport/auth/usrpwd/user:{}", json!(VIEWER_USER)),
        format!("transport/auth/usrpwd/password:{}", json!(password)),
    ];
    cfg.extend(tls.client_cfg(VIEWER_USER)?);
    Ok(cfg)
}

/// The `--cfg KEY:VALUE` items that turn a server session into the secure router: router mode,
/// user/password authentication from `credentials`, the access-control list, and TLS from
/// `tls`. Fails if the file is unreadable, malformed or lacks a `robot_<k>` user for some robot,
/// or if a file of the TLS directory is missing.
pub fn server_cfg(
    credentials: &Path,
    prefix: &str,
    robot_count: usize,
    tls: &Tls,
) -> Result<Vec<String>> {
    let users = users(credentials)?;
    let missing: Vec<String> = (0..robot_count)
        .map(robot_user)
        .filter(|u| !users.contains(u))
        .collect();
    if !missing.is_empty() {
        bail!(
            "{} has no credentials for {missing:?}: one `robot_<k>:password` line per robot",
            credentials.display()
        );
    }
    let path = credentials
        .canonicalize()
        .with_context(|| format!("cannot resolve {}", credentials.display()))?;
    let mut cfg = vec![
        "mode:\"router\"".to_string(),
        format!(
            "transport/auth/usrpwd/dictionary_file:{}",
            json!(path.display().to_string())
        ),
        format!(
            "access_control:{}",
            access_control(prefix, robot_count, tls.mutual)
        ),
    ];
    cfg.extend(tls.server_cfg()?);
    Ok(cfg)
}

/// The secure profile wired into a server's connection flags — the one wiring of `arena serve
/// --secure` and `arena run|paper|study --secure`: with no listen endpoint, the default one over
/// TLS ([`arena_transport::DEFAULT_ENDPOINT`] as `tls/…`); TLS endpoints only
/// ([`check_tls_listen`]); the profile's `--cfg` items ([`server_cfg`]) appended after the
/// user's, so that nothing can loosen it. With `viewer`, returns the `--cfg` items of a viewer
/// beside the server ([`viewer_cfg`]; the credentials then need a `viewer` line), else none.
pub fn apply(
    connect: &mut arena_transport::ConnectArgs,
    credentials: &Path,
    tls: &Tls,
    robot_count: usize,
    viewer: bool,
) -> Result<Vec<String>> {
    if connect.listen.is_empty() {
        connect.listen = vec![arena_transport::DEFAULT_ENDPOINT.replacen("tcp/", "tls/", 1)];
    }
    check_tls_listen(&connect.listen)?;
    let cfg = server_cfg(credentials, &connect.prefix, robot_count, tls)?;
    connect.cfg.extend(cfg);
    if viewer {
        viewer_cfg(credentials, tls)
    } else {
        Ok(Vec::new())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn credentials_must_cover_every_robot() {
        let dir = tempfile::tempdir().unwrap();
        let tls = Tls {
            dir: dir.path().join("tls"),
            mutual: true,
        };
        crate::certs::generate(&tls.dir, 1, &crate::certs::LOOPBACK_NAMES).unwrap();
        let file = dir.path().join("users.txt");
        std::fs::write(&file, "robot_0:a\nrobot_1:b\n\n").unwrap();
        let cfg = server_cfg(&file, "arena", 2, &tls).unwrap();
        assert_eq!(cfg[0], "mode:\"router\"");
        assert!(cfg[2].starts_with("access_control:{"));
        assert!(cfg[2].contains("cert_common_names"));
        assert!(cfg.contains(&"transport/link/tls/enable_mtls:true".to_string()));
        assert!(cfg
            .iter()
            .any(|c| c.starts_with("transport/link/tls/listen_private_key:")));
        let err = server_cfg(&file, "arena", 3, &tls).unwrap_err().to_string();
        assert!(err.contains("robot_2"), "{err}");
        std::fs::write(&file, "robot_0\n").unwrap();
        assert!(server_cfg(&file, "arena", 1, &tls).is_err());
        assert!(server_cfg(&dir.path().join("none"), "arena", 1, &tls).is_err());
        // A TLS directory without the server's key.
        std::fs::write(&file, "robot_0:a\n").unwrap();
        std::fs::remove_file(tls.dir.join(crate::certs::SERVER_KEY)).unwrap();
        let err = server_cfg(&file, "arena", 1, &tls).unwrap_err().to_string();
        assert!(err.contains("server.key"), "{err}");
    }

    #[test]
    fn the_profile_listens_on_tls_endpoints_only() {
        let ok =
            |l: &[&str]| check_tls_listen(&l.iter().map(|s| s.to_string()).collect::<Vec<_>>());
        assert!(ok(&["tls/127.0.0.1:0"]).is_ok());
        assert!(ok(&[]).is_err());
        assert!(ok(&["tls/127.0.0.1:0", "tcp/127.0.0.1:7447"]).is_err());
    }

    #[test]
    fn without_mutual_tls_subjects_are_user_names_only() {
        let acl = access_control("arena", 1, false).to_string();
        assert!(!acl.contains("cert_common_names"), "{acl}");
    }

    #[test]
    fn each_agent_is_allowed_only_its_own_keys() {
        let acl = access_control("arena", 2, true);
        assert_eq!(acl["default_permission"], "deny");
        let rules = acl["rules"].as_array().unwrap();
        let robots: Vec<&Value> = rules
            .iter()
            .filter(|r| r["id"].as_str().unwrap().starts_with("robot_"))
            .collect();
        let text = serde_json::to_string(&robots).unwrap();
        assert!(!text.contains("truth"), "{text}");
        // The viewer only subscribes and receives, on the watchers' keys.
        let viewer: Vec<&Value> = rules
            .iter()
            .filter(|r| r["id"].as_str().unwrap().starts_with("viewer "))
            .collect();
        assert_eq!(viewer.len(), 2);
        for rule in viewer {
            let allowed = [
                "arena/truth",
                "arena/truth/robot_$*/obs",
                "arena/status",
                "arena/robot_$*/telemetry",
            ];
            for key in rule["key_exprs"].as_array().unwrap() {
                assert!(allowed.contains(&key.as_str().unwrap()), "{rule}");
            }
            assert!(
                !rule["messages"].to_string().contains("liveliness"),
                "{rule}"
            );
            let ingress_put = rule["flows"].to_string().contains("ingress")
                && rule["messages"].to_string().contains("put");
            assert!(!ingress_put, "the viewer may not publish: {rule}");
        }
        let of = |user: &str| -> Vec<&Value> {
            rules
                .iter()
                .filter(|r| r["id"].as_str().unwrap().starts_with(&format!("{user} ")))
                .collect()
        };
        for (me, other) in [("robot_0", "robot_1"), ("robot_1", "robot_0")] {
            let mine = serde_json::to_string(&of(me)).unwrap();
            assert!(mine.contains(&format!("arena/{me}/cmd_vel")));
            assert!(mine.contains(&format!("arena/{me}/obs")));
            assert!(!mine.contains(&format!("arena/{other}/")), "{mine}");
        }
        // The only token an agent may declare is its own: never the server's.
        for rule in rules {
            let has = |field: &str, v: &str| rule[field].as_array().unwrap().iter().any(|x| x == v);
            if has("flows", "ingress") && has("messages", "liveliness_token") {
                let keys = rule["key_exprs"].as_array().unwrap();
                assert!(
                    keys.iter().all(|k| k.as_str().unwrap().ends_with("/agent")),
                    "{rule}"
                );
            }
        }
    }
}
