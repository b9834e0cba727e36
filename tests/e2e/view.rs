//! `arena view` in a real browser (headless Chromium): the live page of an `arena run --view`
//! and the replay of a finished run's records are drawn where the ground truth says, and the
//! tick advances. Chromium is Debian's `chromium` (`.ci/run` installs it), or `ARENA_CHROMIUM`.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use arena_records::{read_csv, TickRow};
use arena_tests::{wait_until, Launch, Proc};
use serde_json::Value;

/// The page's layout (view/src/viewer.html): a 600 px canvas at the page's top left, the
/// arena square inside a 20 px margin, y up.
const CANVAS_PX: f64 = 600.0;
const MARGIN_PX: f64 = 20.0;
const ARENA_SIDE_M: f64 = 2.5;
/// The robots' fill colours, by id, as the page draws them.
const COLORS: [[u8; 3]; 3] = [[0x1f, 0x77, 0xb4], [0x2c, 0xa0, 0x2c], [0x94, 0x67, 0xbd]];

/// Where the page draws arena point (x, y): the documented layout, not the page's own numbers.
fn pixel_of(x_m: f64, y_m: f64) -> (f64, f64) {
    let scale = (CANVAS_PX - 2.0 * MARGIN_PX) / ARENA_SIDE_M;
    (
        MARGIN_PX + x_m * scale,
        MARGIN_PX + (ARENA_SIDE_M - y_m) * scale,
    )
}

fn chromium_binary() -> PathBuf {
    std::env::var_os("ARENA_CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("chromium"))
}

/// Runs headless Chromium on `url` with `mode` (`--dump-dom` or `--screenshot=FILE`), letting
/// the page run for `budget_ms` of virtual time; returns its stdout. Bounded: killed after 60 s.
fn chromium(dir: &Path, url: &str, mode: &str, budget_ms: u32) -> Result<String> {
    let profile = tempfile::tempdir_in(dir)?;
    let mut child = Command::new(chromium_binary())
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--no-first-run",
            "--disable-extensions",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--force-device-scale-factor=1",
            "--window-size=1000,620",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(format!("--virtual-time-budget={budget_ms}"))
        .arg(mode)
        .arg(url)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .with_context(|| {
            format!(
                "cannot start {} (install Debian's `chromium`, or set ARENA_CHROMIUM)",
                chromium_binary().display()
            )
        })?;
    let mut stdout = child.stdout.take().expect("piped");
    let reader = std::thread::spawn(move || {
        let mut out = String::new();
        let _ = stdout.read_to_string(&mut out);
        out
    });
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Some(status) = child.try_wait()? {
            let out = reader.join().map_err(|_| anyhow!("reader panicked"))?;
            if !status.success() {
                bail!("chromium exited with {status}");
            }
            return Ok(out);
        }
        if Instant::now() >= deadline {
            let _ = child.kill();
            let _ = child.wait();
            bail!("chromium did not finish within 60 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The page's read-back (`<pre id="readback">`, JSON of what it drew last) from a DOM dump.
fn readback(dom: &str) -> Result<Value> {
    let start = dom
        .find("<pre id=\"readback\">")
        .ok_or_else(|| anyhow!("no read-back in the page"))?
        + "<pre id=\"readback\">".len();
    let end = start
        + dom[start..]
            .find("</pre>")
            .ok_or_else(|| anyhow!("unterminated read-back"))?;
    let text = dom[start..end]
        .replace("&quot;", "\"")
        .replace("&amp;", "&");
    if text.is_empty() {
        bail!("the page drew nothing");
    }
    Ok(serde_json::from_str(&text)?)
}

/// The URL a process printed after `prefix` (e.g. `viewer: http://127.0.0.1:PORT/`).
pub(crate) fn printed_url(proc: &mut Proc, prefix: &str) -> Result<String> {
    let mut url = None;
    wait_until(Duration::from_secs(30), "the viewer's URL", || {
        url = proc.log_text().lines().find_map(|line| {
            let rest = &line[line.find(prefix)? + prefix.len()..];
            let start = rest.find("http://")?;
            Some(rest[start..].trim().to_string())
        });
        url.is_some() || !proc.running()
    })?;
    url.ok_or_else(|| anyhow!("no URL printed; log:\n{}", proc.log_text()))
}

/// `GET path` from the viewer at `url`: (status, body).
pub(crate) fn http_get(url: &str, path: &str) -> Result<(u16, String)> {
    let host = url
        .trim_start_matches("http://")
        .trim_end_matches('/')
        .to_string();
    let mut stream = TcpStream::connect(&host)?;
    stream.set_read_timeout(Some(Duration::from_secs(10)))?;
    write!(stream, "GET {path} HTTP/1.1\r\nHost: {host}\r\n\r\n")?;
    let mut answer = String::new();
    stream.read_to_string(&mut answer)?;
    let status = answer
        .split(' ')
        .nth(1)
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| anyhow!("bad answer {answer:?}"))?;
    let body = answer
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    Ok((status, body))
}

fn truth_at(rows: &[TickRow], tick: u64) -> Vec<&TickRow> {
    let mut at: Vec<&TickRow> = rows.iter().filter(|r| r.tick == tick).collect();
    at.sort_by_key(|r| r.robot);
    at
}

/// Checks that every robot of the read-back is drawn at its truth of the read-back's tick, in
/// its reflex state.
fn assert_drawn_at_truth(page: &Value, rows: &[TickRow]) {
    assert_drawn_at(page, rows, true)
}

/// Checks that every robot of the read-back is drawn at its truth of the read-back's tick (and
/// shown in its reflex state if `reflex`).
fn assert_drawn_at(page: &Value, rows: &[TickRow], reflex: bool) {
    let tick = page["tick"].as_u64().expect("a tick");
    let truth = truth_at(rows, tick);
    let drawn = page["robots"].as_array().unwrap();
    assert_eq!(drawn.len(), truth.len(), "{page}");
    for (robot, row) in drawn.iter().zip(&truth) {
        let (x, y) = pixel_of(row.x_m, row.y_m);
        let (px, py) = (
            robot["x_px"].as_f64().unwrap(),
            robot["y_px"].as_f64().unwrap(),
        );
        assert!(
            (px - x).abs() < 0.01 && (py - y).abs() < 0.01,
            "robot {} drawn at ({px}, {py}), its truth at tick {tick} is at ({x}, {y})",
            row.robot
        );
        if reflex {
            assert_eq!(robot["reflex"].as_str().unwrap(), row.reflex.to_string());
        }
    }
}

/// Checks a frame's scan: robot `robot`'s of the frame's tick, 360 rays, drawn at the robot's
/// truth pose of that tick.
fn assert_scan_of(frame: &Value, robot: usize, rows: &[TickRow]) {
    let tick = frame["tick"].as_u64().unwrap();
    let scan = &frame["scan"];
    assert_eq!(scan["robot"].as_u64(), Some(robot as u64), "{frame}");
    assert_eq!(scan["tick"].as_u64(), Some(tick));
    assert_eq!(scan["ranges_m"].as_array().unwrap().len(), 360);
    let row = truth_at(rows, tick)[robot];
    assert_eq!(scan["x_m"].as_f64().unwrap(), row.x_m);
    assert_eq!(scan["y_m"].as_f64().unwrap(), row.y_m);
}

#[test]
fn live_view_of_a_run_draws_the_truth_and_advances() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    // Real time at 10 ticks/s: the page is watched while the run goes (24 s: two headless
    // Chromium page loads fit in it on a loaded machine, where one can take several seconds
    // to start). DQN agents report a reward in their telemetry, which the page must show
    // (through the server's truth).
    let mut run = Launch::run()
        .realtime(10)
        .ticks(240)
        .seed(5)
        .policy("dqn")
        .quiet()
        .view()
        .http_any_port()
        .out(&out)
        .name("arena run --view")
        .start(&dir.path().join("run.log"))
        .unwrap();
    let url = printed_url(&mut run, "viewer: ").unwrap();
    wait_until(Duration::from_secs(30), "the first truth", || {
        http_get(&url, "/api/state").is_ok_and(|(_, body)| !body.contains("\"tick\":null"))
    })
    .unwrap();
    let first = readback(&chromium(dir.path(), &url, "--dump-dom", 1500).unwrap()).unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let second = readback(&chromium(dir.path(), &url, "--dump-dom", 1500).unwrap()).unwrap();
    assert_eq!(first["mode"], "live");
    let (t1, t2) = (
        first["tick"].as_u64().unwrap(),
        second["tick"].as_u64().unwrap(),
    );
    assert!(t2 > t1, "the tick did not advance: {t1} then {t2}");
    assert!(second["frames_drawn"].as_u64().unwrap() >= 2, "{second}");
    // Robot 0 is selected by default: its scan is drawn (in a 2.5 m square every ray hits).
    assert!(
        second["scan_rays_drawn"].as_u64().unwrap() > 300,
        "{second}"
    );
    let (_, body) = http_get(&url, "/api/state").unwrap();
    let state: Value = serde_json::from_str(&body).unwrap();
    for robot in state["robots"].as_array().unwrap() {
        assert!(
            robot["reward_mean"].is_f64(),
            "no rolling reward reached the viewer: {robot}"
        );
    }
    run.expect_success(Duration::from_secs(60));
    let rows: Vec<TickRow> = read_csv(&out.join("ticks.csv")).unwrap().unwrap();
    assert_drawn_at_truth(&first, &rows);
    assert_drawn_at_truth(&second, &rows);
}

/// A finished lockstep `arena run` of `ticks` ticks in `out` (random policy, with `run.mcap`;
/// its log beside `out`).
fn record_run(out: &Path, ticks: u64, seed: u64, robots: usize) {
    Launch::run()
        .quiet()
        .ticks(ticks)
        .seed(seed)
        .robots(robots)
        .out(out)
        .start(&out.with_extension("log"))
        .unwrap()
        .expect_success(Duration::from_secs(180));
}

/// `arena view PATH` on a free port, logging to `log`: the process and the page's URL.
fn replay_view(path: &Path, log: &Path) -> (Proc, String) {
    let mut view = Launch::arena("view")
        .arg(path.display().to_string())
        .http_any_port()
        .start(log)
        .unwrap();
    let url = printed_url(&mut view, "replay of ").unwrap();
    let url = url[url.find("http://").unwrap()..].to_string();
    (view, url)
}

#[test]
fn replay_draws_the_records_and_plays() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    record_run(&out, 300, 7, 3);
    let (mut view, url) = replay_view(&out, &dir.path().join("view.log"));
    let rows: Vec<TickRow> = read_csv(&out.join("ticks.csv")).unwrap().unwrap();

    // The API: tick 150 is the records' tick 150, to the bit; bad parameters are refused.
    let (status, body) = http_get(&url, "/api/state?tick=150&robot=1").unwrap();
    assert_eq!(status, 200, "{body}");
    let frame: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(
        (frame["tick"].as_u64(), frame["last_tick"].as_u64()),
        (Some(150), Some(299))
    );
    for (robot, row) in frame["robots"]
        .as_array()
        .unwrap()
        .iter()
        .zip(truth_at(&rows, 150))
    {
        assert_eq!(robot["x_m"].as_f64().unwrap(), row.x_m);
        assert_eq!(robot["y_m"].as_f64().unwrap(), row.y_m);
        assert_eq!(robot["heading_rad"].as_f64().unwrap(), row.heading_rad);
    }
    // The scan of robot 1 at tick 150, from the run's run.mcap.
    assert_scan_of(&frame, 1, &rows);
    assert_eq!(http_get(&url, "/api/state?tick=abc").unwrap().0, 400);
    assert_eq!(http_get(&url, "/nothing").unwrap().0, 404);

    // A screenshot of tick 150, paused: each robot's disc has its colour at its true position.
    let png_path = dir.path().join("replay.png");
    chromium(
        dir.path(),
        &format!("{url}?tick=150&paused=1"),
        &format!("--screenshot={}", png_path.display()),
        1500,
    )
    .unwrap();
    let image = decode_png(&png_path).unwrap();
    let pixel = |x: f64, y: f64| image.rgb(x.round() as usize, y.round() as usize);
    let close = |a: [u8; 3], b: [u8; 3]| a.iter().zip(b).all(|(p, q)| p.abs_diff(q) <= 12);
    for row in truth_at(&rows, 150) {
        let (x, y) = pixel_of(row.x_m, row.y_m);
        let seen = pixel(x, y);
        assert!(
            close(seen, COLORS[row.robot]),
            "robot {}: pixel ({x:.0}, {y:.0}) is {seen:?}, expected its colour {:?}",
            row.robot,
            COLORS[row.robot]
        );
    }
    // The check can fail: where robot 0 was long before, with nobody near, is not its colour.
    let now = truth_at(&rows, 150);
    if let Some(old) = truth_at(&rows, 0).into_iter().find(|old| {
        now.iter()
            .all(|r| (r.x_m - old.x_m).hypot(r.y_m - old.y_m) > 0.4)
    }) {
        let (x, y) = pixel_of(old.x_m, old.y_m);
        assert!(
            !close(pixel(x, y), COLORS[old.robot]),
            "a robot where none is"
        );
    }
    let paused = readback(
        &chromium(
            dir.path(),
            &format!("{url}?tick=150&paused=1"),
            "--dump-dom",
            1500,
        )
        .unwrap(),
    )
    .unwrap();
    assert_eq!(paused["tick"].as_u64(), Some(150));
    assert_drawn_at_truth(&paused, &rows);
    // Robot 2 selected: the page draws its scan of tick 150.
    let selected = readback(
        &chromium(
            dir.path(),
            &format!("{url}?tick=150&paused=1&robot=2"),
            "--dump-dom",
            1500,
        )
        .unwrap(),
    )
    .unwrap();
    assert_eq!(selected["scan_tick"].as_u64(), Some(150), "{selected}");
    assert!(
        selected["scan_rays_drawn"].as_u64().unwrap() > 300,
        "{selected}"
    );
    // Playing at 100 ticks/s from tick 100: the page moves on by itself.
    let playing = readback(
        &chromium(
            dir.path(),
            &format!("{url}?tick=100&speed=100"),
            "--dump-dom",
            2000,
        )
        .unwrap(),
    )
    .unwrap();
    assert!(playing["tick"].as_u64().unwrap() > 110, "{playing}");
    assert_drawn_at_truth(&playing, &rows);
    view.kill();
}

/// `arena view FILE.mcap`: a bare run.mcap (no records beside it) replays its poses and scans;
/// a copy cut short (what a killed server leaves) replays up to its last whole chunk.
#[test]
fn replay_of_a_bare_mcap_file_draws_its_truth_and_scans() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    record_run(&out, 3000, 8, 2);
    let rows: Vec<TickRow> = read_csv(&out.join("ticks.csv")).unwrap().unwrap();
    let bare = dir.path().join("bare");
    std::fs::create_dir(&bare).unwrap();
    let whole = std::fs::read(out.join("run.mcap")).unwrap();
    std::fs::write(bare.join("run.mcap"), &whole).unwrap();
    // Cut in the middle of the data: no summary, no footer, a torn last chunk.
    std::fs::write(bare.join("cut.mcap"), &whole[..whole.len() / 2]).unwrap();
    let view = |file: &str| replay_view(&bare.join(file), &dir.path().join(format!("{file}.log")));

    let (mut whole_view, url) = view("run.mcap");
    let (status, body) = http_get(&url, "/api/state?tick=1234&robot=0").unwrap();
    assert_eq!(status, 200, "{body}");
    let frame: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(
        (frame["first_tick"].as_u64(), frame["last_tick"].as_u64()),
        (Some(0), Some(2999))
    );
    assert!(
        frame["status"].as_str().unwrap().contains("run.mcap"),
        "{frame}"
    );
    for (robot, row) in frame["robots"]
        .as_array()
        .unwrap()
        .iter()
        .zip(truth_at(&rows, 1234))
    {
        assert_eq!(robot["x_m"].as_f64().unwrap(), row.x_m);
        assert_eq!(robot["y_m"].as_f64().unwrap(), row.y_m);
        let heading = robot["heading_rad"].as_f64().unwrap();
        assert!(
            (heading - row.heading_rad).abs() < 1e-9,
            "{heading} {}",
            row.heading_rad
        );
    }
    assert_scan_of(&frame, 0, &rows);
    let page = readback(
        &chromium(
            dir.path(),
            &format!("{url}?tick=2500&paused=1&robot=1"),
            "--dump-dom",
            1500,
        )
        .unwrap(),
    )
    .unwrap();
    assert_eq!(page["tick"].as_u64(), Some(2500));
    assert_drawn_at(&page, &rows, false);
    assert_eq!(page["scan_tick"].as_u64(), Some(2500), "{page}");
    assert!(page["scan_rays_drawn"].as_u64().unwrap() > 300, "{page}");
    whole_view.kill();

    let (mut cut_view, url) = view("cut.mcap");
    let frame: Value =
        serde_json::from_str(&http_get(&url, "/api/state?tick=999999&robot=1").unwrap().1).unwrap();
    let last = frame["last_tick"].as_u64().unwrap();
    assert!(
        (500..2999).contains(&last),
        "the cut file replays to {last}"
    );
    assert_eq!(
        frame["tick"].as_u64(),
        Some(last),
        "a tick past the end is the last"
    );
    assert!(
        frame["status"].as_str().unwrap().contains("cut short"),
        "{frame}"
    );
    for (robot, row) in frame["robots"]
        .as_array()
        .unwrap()
        .iter()
        .zip(truth_at(&rows, last))
    {
        assert_eq!(robot["x_m"].as_f64().unwrap(), row.x_m);
    }
    assert_scan_of(&frame, 1, &rows);
    cut_view.kill();
}

struct Image {
    width: usize,
    channels: usize,
    data: Vec<u8>,
}

impl Image {
    fn rgb(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.width + x) * self.channels;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }
}

fn decode_png(path: &Path) -> Result<Image> {
    let decoder = png::Decoder::new(std::fs::File::open(path)?);
    let mut reader = decoder.read_info()?;
    let mut data = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut data)?;
    let channels = match info.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        other => bail!("unexpected PNG colour type {other:?}"),
    };
    if info.bit_depth != png::BitDepth::Eight {
        bail!("unexpected PNG bit depth {:?}", info.bit_depth);
    }
    data.truncate(info.buffer_size());
    Ok(Image {
        width: info.width as usize,
        channels,
        data,
    })
}
