//! The credentials of the secure profile over TLS (docs/design.md §8.3), made in-process so that
//! nothing needs to be installed: a certificate authority, the server's certificate, and for
//! every user (`robot_<k>`, `viewer`) a random password, a client certificate whose common name
//! is the user, and a Zenoh client configuration that uses them. `arena certs DIR` writes them
//! for a lab to keep; `arena run --secure` (and `arena paper|study --secure`) makes a fresh set
//! per run in a private temporary directory, removed when the run ends.
//!
//! Layout of DIR (every file 0600, DIR 0700 on Unix):
//!
//! | file | what |
//! |---|---|
//! | `ca.pem` | the authority's certificate (its key is never written: no more certificates can be signed with it) |
//! | `server.pem`, `server.key` | the server's certificate (for the names given: IP addresses or DNS names) and key |
//! | `users.txt` | `user:password` lines, the `arena serve --secure` dictionary |
//! | `<user>.pem`, `<user>.key` | the user's client certificate (common name `<user>`) and key |
//! | `<user>.json5` | the user's Zenoh configuration: client mode, user and password, the CA, its certificate and key |

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use serde_json::json;

use crate::secure::{robot_user, VIEWER_USER};

/// The authority's certificate in a TLS directory.
pub const CA_CERT: &str = "ca.pem";
/// The server's certificate in a TLS directory.
pub const SERVER_CERT: &str = "server.pem";
/// The server's private key in a TLS directory.
pub const SERVER_KEY: &str = "server.key";
/// The `user:password` dictionary in a directory made by [`generate`].
pub const CREDENTIALS: &str = "users.txt";

/// The names a server certificate made for loopback carries: agents connect to
/// `tls/127.0.0.1:PORT` or `tls/localhost:PORT`.
pub const LOOPBACK_NAMES: [&str; 2] = ["127.0.0.1", "localhost"];

/// How long the certificates [`generate`] makes are valid, in days (from one day before now).
pub const VALID_DAYS: i64 = 365;

/// Bytes of randomness in a generated password (hex-encoded: twice as many characters).
const PASSWORD_BYTES: usize = 24;

/// `user`'s client certificate in a TLS directory.
pub fn client_cert(dir: &Path, user: &str) -> PathBuf {
    dir.join(format!("{user}.pem"))
}

/// `user`'s private key in a TLS directory.
pub fn client_key(dir: &Path, user: &str) -> PathBuf {
    dir.join(format!("{user}.key"))
}

/// `user`'s Zenoh client configuration in a directory made by [`generate`]
/// (`--zenoh-config`).
pub fn client_config(dir: &Path, user: &str) -> PathBuf {
    dir.join(format!("{user}.json5"))
}

/// The users of an arena of `robot_count` robots: `robot_0` … and `viewer`.
pub fn users(robot_count: usize) -> Vec<String> {
    (0..robot_count)
        .map(robot_user)
        .chain([VIEWER_USER.to_string()])
        .collect()
}

/// Makes a directory that only its owner may read (0700 on Unix).
pub fn private_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
            .with_context(|| format!("cannot restrict {}", dir.display()))?;
    }
    Ok(())
}

/// Writes `text` to a new file `path` that only its owner may read (0600 on Unix), replacing
/// any file of that name.
fn write_private(path: &Path, text: &str) -> Result<()> {
    let _ = std::fs::remove_file(path);
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let mut file = options
        .open(path)
        .with_context(|| format!("cannot create {}", path.display()))?;
    file.write_all(text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))
}

/// A random password (hex: no `:` and nothing to quote).
fn password() -> Result<String> {
    let mut bytes = [0u8; PASSWORD_BYTES];
    getrandom::fill(&mut bytes).map_err(|e| anyhow::anyhow!("no randomness: {e}"))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Certificate parameters valid for [`VALID_DAYS`] from yesterday, with common name `name`.
fn params(names: &[&str], common_name: &str) -> Result<CertificateParams> {
    let mut params =
        CertificateParams::new(names.iter().map(|s| s.to_string()).collect::<Vec<_>>())
            .context("not a valid certificate name")?;
    params.distinguished_name = rcgen::DistinguishedName::new();
    params
        .distinguished_name
        .push(DnType::CommonName, common_name);
    let now = time::OffsetDateTime::now_utc();
    params.not_before = now - time::Duration::days(1);
    params.not_after = now + time::Duration::days(VALID_DAYS);
    params.use_authority_key_identifier_extension = true;
    Ok(params)
}

/// Writes a fresh set of credentials for `robot_count` robots into `dir` (made private; files
/// of the same names are replaced): see the module docs. `server_names` are the IP addresses
/// and DNS names agents may reach the server by (its certificate is valid for those only).
pub fn generate(dir: &Path, robot_count: usize, server_names: &[&str]) -> Result<()> {
    private_dir(dir)?;
    let ca_key = KeyPair::generate()?;
    // A name of its own: a client that trusts another Arena authority must not even find a
    // candidate issuer for this one's certificates.
    let ca_name = format!("Arena certificate authority {}", &password()?[..8]);
    let mut ca = params(&[], &ca_name)?;
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    ca.use_authority_key_identifier_extension = false;
    let ca_cert = ca.self_signed(&ca_key)?;
    write_private(&dir.join(CA_CERT), &ca_cert.pem())?;
    let issuer = Issuer::new(ca, ca_key);

    let leaf = |names: &[&str], common_name: &str, usage: ExtendedKeyUsagePurpose| -> Result<_> {
        let key = KeyPair::generate()?;
        let mut p = params(names, common_name)?;
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        p.extended_key_usages = vec![usage];
        let cert = p.signed_by(&key, &issuer)?;
        Ok((cert.pem(), key.serialize_pem()))
    };
    let (cert, key) = leaf(
        server_names,
        "Arena server",
        ExtendedKeyUsagePurpose::ServerAuth,
    )?;
    write_private(&dir.join(SERVER_CERT), &cert)?;
    write_private(&dir.join(SERVER_KEY), &key)?;

    let mut dictionary = String::new();
    for user in users(robot_count) {
        let secret = password()?;
        dictionary.push_str(&format!("{user}:{secret}\n"));
        let (cert, key) = leaf(&[], &user, ExtendedKeyUsagePurpose::ClientAuth)?;
        write_private(&client_cert(dir, &user), &cert)?;
        write_private(&client_key(dir, &user), &key)?;
        let config = client_zenoh_config(dir, &user, &secret)?;
        write_private(
            &client_config(dir, &user),
            &serde_json::to_string_pretty(&config)?,
        )?;
    }
    write_private(&dir.join(CREDENTIALS), &dictionary)?;
    Ok(())
}

/// The Zenoh configuration of `user` (password `secret`) with the files of TLS directory `dir`:
/// client mode, user/password authentication, the CA to verify the server by, and the user's
/// certificate for mutual TLS.
fn client_zenoh_config(dir: &Path, user: &str, secret: &str) -> Result<serde_json::Value> {
    let dir = dir
        .canonicalize()
        .with_context(|| format!("cannot resolve {}", dir.display()))?;
    let path = |p: PathBuf| p.display().to_string();
    Ok(json!({
        "mode": "client",
        "transport": {
            "auth": { "usrpwd": { "user": user, "password": secret } },
            "link": { "tls": {
                "root_ca_certificate": path(dir.join(CA_CERT)),
                "enable_mtls": true,
                "connect_certificate": path(client_cert(&dir, user)),
                "connect_private_key": path(client_key(&dir, user)),
            } },
        },
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generate_writes_private_files_with_a_password_per_user() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("tls");
        generate(&dir, 2, &LOOPBACK_NAMES).unwrap();
        let text = std::fs::read_to_string(dir.join(CREDENTIALS)).unwrap();
        let lines: Vec<(&str, &str)> = text.lines().map(|l| l.split_once(':').unwrap()).collect();
        let names: Vec<&str> = lines.iter().map(|(u, _)| *u).collect();
        assert_eq!(names, ["robot_0", "robot_1", "viewer"]);
        assert!(lines.iter().all(|(_, p)| p.len() == 2 * PASSWORD_BYTES));
        assert_ne!(lines[0].1, lines[1].1);
        let config = std::fs::read_to_string(client_config(&dir, "robot_1")).unwrap();
        assert!(config.contains(lines[1].1), "{config}");
        assert!(config.contains("robot_1.key"), "{config}");
        for file in [
            CA_CERT,
            SERVER_CERT,
            SERVER_KEY,
            "viewer.key",
            "robot_0.pem",
        ] {
            assert!(dir.join(file).is_file(), "{file}");
        }
        assert!(!std::fs::read_dir(&dir)
            .unwrap()
            .any(|e| e.unwrap().file_name() == "ca.key"));
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode(&dir), 0o700);
            for entry in std::fs::read_dir(&dir).unwrap() {
                assert_eq!(mode(&entry.unwrap().path()), 0o600);
            }
        }
        // A second set replaces the first: new passwords.
        generate(&dir, 2, &LOOPBACK_NAMES).unwrap();
        assert_ne!(
            std::fs::read_to_string(dir.join(CREDENTIALS)).unwrap(),
            text
        );
    }
}
