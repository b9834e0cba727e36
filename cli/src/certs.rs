//! `arena certs DIR`: the secure profile's credentials (`arena_server::certs`).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

#[derive(Args)]
pub struct CertsArgs {
    /// The directory (created, private; files of the same names are replaced).
    #[arg(value_name = "DIR")]
    dir: PathBuf,
    /// Number of robots.
    #[arg(long, default_value_t = 2)]
    robots: usize,
    /// A name (IP address or DNS name) agents reach the server by (repeatable; default
    /// 127.0.0.1 and localhost): the server's certificate is valid for these only.
    #[arg(long = "name", value_name = "HOST")]
    names: Vec<String>,
}

pub fn main(args: CertsArgs) -> Result<()> {
    let names: Vec<&str> = if args.names.is_empty() {
        arena_server::certs::LOOPBACK_NAMES.to_vec()
    } else {
        args.names.iter().map(String::as_str).collect()
    };
    arena_server::certs::generate(&args.dir, args.robots, &names)?;
    println!(
        "credentials for {} robots and the viewer in {} (server certificate for {})",
        args.robots,
        args.dir.display(),
        names.join(", ")
    );
    Ok(())
}
