//! `zenoh-router`: a stock Zenoh router for the tests — the zenoh crate's router, configured
//! only as every Arena process is (listen on the given endpoints, multicast scouting off, never
//! all interfaces) and with none of Arena's code: what a lab runs as `zenohd` between its
//! machines. Prints `listening on <endpoint>` and routes until killed.
//!
//! ```text
//! zenoh-router tcp/127.0.0.1:7448 [tcp/127.0.0.1:7449 ...]
//! ```

use anyhow::{bail, Context, Result};
use zenoh::Wait;

fn main() -> Result<()> {
    let endpoints: Vec<String> = std::env::args().skip(1).collect();
    if endpoints.is_empty() {
        bail!("usage: zenoh-router ENDPOINT... (e.g. tcp/127.0.0.1:7448)");
    }
    for endpoint in &endpoints {
        if endpoint.contains("0.0.0.0") || endpoint.contains("[::]") {
            bail!("{endpoint}: a router here never listens on all interfaces");
        }
    }
    let mut config = zenoh::Config::default();
    let set = |config: &mut zenoh::Config, key: &str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(|e| anyhow::anyhow!("{key}: {e}"))
    };
    set(&mut config, "mode", "\"router\"".into())?;
    set(
        &mut config,
        "listen/endpoints",
        serde_json::to_string(&endpoints)?,
    )?;
    set(&mut config, "scouting/multicast/enabled", "false".into())?;
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .context("cannot open the router's session")?;
    for endpoint in &endpoints {
        println!("listening on {endpoint}");
    }
    let _session = session;
    loop {
        std::thread::park();
    }
}
