//! `arena serve`: one run of the arena served over Zenoh to agents started by hand
//! (`arena_server::net`), optionally under the secure profile and with a viewer beside it.

use std::path::PathBuf;
use std::sync::atomic::AtomicU64;
use std::sync::Arc;

use anyhow::{Context, Result};
use arena_server::net::{self, ServeOptions};
use arena_transport::ConnectArgs;
use clap::Args;

use crate::flags::{ConfigArgs, Ros2Flags, ViewFlags};

#[derive(Args)]
pub struct ServeArgs {
    #[command(flatten)]
    config: ConfigArgs,
    #[command(flatten)]
    connect: ConnectArgs,
    /// The secure profile: be the experiment's Zenoh router over TLS (needs --tls), require a
    /// user and password (`user:password` lines of FILE, one `robot_<k>` per robot) and let
    /// agent k touch only its own keys. Agents then connect in client mode with
    /// `--zenoh-config DIR/robot_<k>.json5` (as made by `arena certs DIR`).
    #[arg(long, value_name = "FILE")]
    secure: Option<PathBuf>,
    /// With --secure: the TLS directory (ca.pem, server.pem, server.key: `arena certs DIR` or
    /// scripts/make-certs.sh). The server listens on tls/… endpoints only (default
    /// tls/127.0.0.1:7447).
    #[arg(long, value_name = "DIR", requires = "secure")]
    tls: Option<PathBuf>,
    /// With --secure: mutual TLS. Every client shows a certificate signed by DIR/ca.pem whose
    /// common name is its user (robot_<k>, viewer), checked by the access-control list.
    #[arg(long, requires = "tls")]
    mtls: bool,
    #[command(flatten)]
    view: ViewFlags,
    #[command(flatten)]
    ros2: Ros2Flags,
    /// Write FILE (JSON, `arena_records::ServeReady`: the endpoints with their bound ports,
    /// the prefix, the pid) once the listeners are bound, before waiting for agents: how a
    /// program that starts a server learns that it is up and where.
    #[arg(long, value_name = "FILE")]
    ready_file: Option<PathBuf>,
}

pub fn main(mut args: ServeArgs) -> Result<()> {
    let config = args.config.resolve()?;
    if args.config.print_config {
        print!("{}", config.to_toml());
        return Ok(());
    }
    crate::flags::refuse_ros2_under_secure(args.secure.is_some(), &args.ros2)?;
    let mut viewer_cfg = Vec::new();
    if let Some(credentials) = &args.secure {
        let tls = arena_server::secure::Tls {
            dir: args.tls.clone().context(
                "--secure needs --tls DIR (the server's certificate and key and the \
                 authority's certificate: `arena certs DIR` makes them)",
            )?,
            mutual: args.mtls,
        };
        viewer_cfg = arena_server::secure::apply(
            &mut args.connect,
            credentials,
            &tls,
            config.sim.robot_count,
            args.view.view,
        )?;
        tracing::info!(
            "secure profile: router over TLS{}, user/password authentication and per-robot access control",
            if tls.mutual { " (mutual)" } else { "" }
        );
    }
    let out_dir = args.config.out_dir(&config);
    let out_dir_shown = out_dir.display().to_string();
    let listening = net::listen(ServeOptions {
        config,
        connect: args.connect.clone(),
        out_dir,
        progress: Arc::new(AtomicU64::new(0)),
        cancel: crate::cancel_on_ctrl_c(),
        ros2: args.ros2.config(),
        foxglove: args.ros2.foxglove()?,
    })?;
    let viewer = match args.view.address() {
        Some(http) => {
            let requested = args
                .connect
                .listen
                .first()
                .map_or(arena_transport::DEFAULT_ENDPOINT, String::as_str);
            let endpoint = listening.endpoint(requested)?;
            Some(arena_view::beside(
                &endpoint,
                &args.connect,
                &viewer_cfg,
                &http,
            )?)
        }
        None => None,
    };
    if let Some(path) = &args.ready_file {
        let endpoints = if args.connect.listen.is_empty() {
            vec![listening.endpoint(arena_transport::DEFAULT_ENDPOINT)?]
        } else {
            args.connect
                .listen
                .iter()
                .map(|e| listening.endpoint(e))
                .collect::<Result<_>>()?
        };
        let ready = arena_records::ServeReady {
            schema_version: arena_records::SCHEMA_VERSION,
            endpoints,
            prefix: args.connect.prefix.clone(),
            pid: std::process::id(),
            out_dir: out_dir_shown,
        };
        arena_records::write_json_atomic(path, &ready)?;
    }
    let outcome = listening.run();
    if let Some(viewer) = viewer {
        viewer.close();
    }
    crate::summary::print(&outcome?);
    Ok(())
}
