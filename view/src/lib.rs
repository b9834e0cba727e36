//! `arena view`: a web page that shows a run — live, as a Zenoh node subscribed to what a
//! watcher may read ([`live`]), or replayed from its records ([`replay`]). The `arena` binary
//! serves the page itself ([`http`], loopback by default) with every asset embedded: no CDN,
//! nothing downloaded.
//!
//! | path | answer |
//! |---|---|
//! | `/` | the page (`viewer.html`: canvas, controls, its script inline) |
//! | `/api/state?robot=K&tick=T` | a [`frame::Frame`] as JSON: the latest state live, tick T in a replay; robot K's scan |
//!
//! The page asks for a frame, draws it, and asks again (about 30 times a second): it draws the
//! latest state at its own rate, and nothing it does reaches the simulation's loop.

pub mod frame;
pub mod http;
pub mod live;
pub mod replay;

use std::sync::Arc;

use anyhow::Result;
use arena_transport::{ConnectArgs, Role};

use self::frame::Frame;
use self::http::{HttpServer, Request, Response};
use self::live::Live;
use self::replay::Replay;

pub use self::http::DEFAULT_HTTP;

/// The page, with its script and style inline.
pub const VIEWER_HTML: &str = include_str!("viewer.html");

/// Where frames come from.
pub enum Source {
    /// A running arena, over Zenoh.
    Live(Live),
    /// A run directory's records.
    Replay(Replay),
}

impl Source {
    fn frame(&self, tick: Option<u64>, robot: Option<usize>) -> Frame {
        match self {
            Source::Live(live) => live.frame(robot),
            Source::Replay(replay) => replay.frame(tick, robot),
        }
    }
}

/// A viewer: its HTTP server and its source. Dropping it stops both.
pub struct Viewer {
    http: HttpServer,
    source: Arc<Source>,
}

impl Viewer {
    /// Serves `source` on `http_addr` (`HOST:PORT`; port 0 picks a free port).
    pub fn start(source: Source, http_addr: &str) -> Result<Viewer> {
        let source = Arc::new(source);
        let shared = source.clone();
        let http = HttpServer::start(http_addr, move |request| route(&shared, request))?;
        Ok(Viewer { http, source })
    }

    /// The page's URL.
    pub fn url(&self) -> String {
        self.http.url()
    }

    /// Stops serving, then closes a live source's session.
    pub fn close(self) {
        drop(self.http);
        if let Ok(Source::Live(live)) = Arc::try_unwrap(self.source) {
            live.close();
        }
    }
}

/// A live viewer of the server listening on `endpoint` (in this process: `arena run --view`,
/// `arena serve --view`), connecting with the server's prefix and the `--cfg` items `cfg`
/// (the viewer's credentials under the secure profile), served on `http`. Prints the page's
/// URL.
pub fn beside(endpoint: &str, server: &ConnectArgs, cfg: &[String], http: &str) -> Result<Viewer> {
    let mut connect = ConnectArgs::loopback(Role::Agent, endpoint);
    connect.prefix = server.prefix.clone();
    connect.cfg = cfg.to_vec();
    let viewer = Viewer::start(Source::Live(Live::open(&connect)?), http)?;
    eprintln!("viewer: {}", viewer.url());
    Ok(viewer)
}

fn route(source: &Source, request: &Request) -> Response {
    match request.path.as_str() {
        "/" | "/index.html" => Response::ok("text/html; charset=utf-8", VIEWER_HTML),
        "/api/state" => {
            let tick = match request.param("tick").map(str::parse::<u64>) {
                None => None,
                Some(Ok(tick)) => Some(tick),
                Some(Err(_)) => return Response::error(400, "tick must be a tick number"),
            };
            let robot = match request.param("robot").map(str::parse::<usize>) {
                None => None,
                Some(Ok(robot)) => Some(robot),
                Some(Err(_)) => return Response::error(400, "robot must be a robot index"),
            };
            let frame = source.frame(tick, robot);
            match serde_json::to_vec(&frame) {
                Ok(body) => Response::ok("application/json", body),
                Err(e) => Response::error(500, &format!("cannot encode the frame: {e}")),
            }
        }
        "/favicon.ico" => Response {
            status: 204,
            content_type: "image/x-icon",
            body: Vec::new(),
        },
        _ => Response::error(404, "not found"),
    }
}
