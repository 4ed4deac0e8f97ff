//! The dashboard in a real browser: `device simulate` streams over a pseudo-terminal, `ncasense
//! live --web 127.0.0.1:0` serves it, and headless Chromium, driven over its DevTools protocol
//! (`browser`), opens the page.
//!
//! - [`the_page_follows_the_session_and_its_button_reaches_it`]: the page shows the same mean
//!   estimate as `--json` printed for the frame it shows (within 0.1 mm); its counters go up
//!   between two readings; its "New baseline" button reaches the session (the page shows the
//!   baseline phase, and so do the `--json` lines after the press, then live again); it shows
//!   its latency from the frame's hand-over to its drawing; Ctrl-C (SIGINT) stops `live`
//!   cleanly.
//! - [`dashboard_costs`]: the figures of the README's "Dashboard in the browser" (latency,
//!   `live`'s CPU with 0, 1 and 2 pages at 20 and 200 Hz, its memory while a tab stops reading
//!   for 60 s), printed; it checks only that the measurements were made, not their values.
//! - [`dashboard_screenshots`]: `docs/dashboard.png` (1280x720) and `docs/dashboard-phone.png`
//!   (390x844, the first screen of a phone) of a running page.
//!
//! They need Chromium (`/usr/bin/chromium`, Debian's `chromium` package), so they run only
//! when asked: `cargo test -p ncasense-cli --test web_browser -- --ignored` (as `.ci/run` does
//! for the first; the other two by name with `--nocapture`). Run that way they fail, not skip,
//! when Chromium is missing.

mod browser;
mod common;

use std::io::{BufRead, BufReader, Read};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, ChildStderr, Command, Stdio};
use std::time::{Duration, Instant};

use browser::{cpu_seconds, rss_kib, thread_cpu_seconds, Browser, Tab};
use common::{temp_dir, BIN};
use serde_json::Value;

struct Killed(Child);
impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A simulator streaming over a pseudo-terminal and `live --web` serving it.
struct Served {
    live: Killed,
    _sim: Killed,
    url: String,
    stderr: BufReader<ChildStderr>,
}

/// `device simulate --rate RATE` for `frames` frames and `live --port PTY --web 127.0.0.1:0`
/// with `live_args`, once the dashboard's address is printed.
fn serve(rate: u32, frames: u32, live_args: &[&str], dir: &Path) -> Served {
    let mut sim = Killed(
        Command::new(BIN)
            .args(["device", "simulate", "--rate", &rate.to_string(), "--frames", &frames.to_string(), "--seed", "3"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut pty = String::new();
    BufReader::new(sim.0.stdout.take().unwrap()).read_line(&mut pty).unwrap();
    let pty = pty.trim().to_string();
    assert!(pty.starts_with("/dev/"), "simulator printed {pty:?}");
    let mut live = Killed(
        Command::new(BIN)
            .args(["live", "--port", &pty, "--web", "127.0.0.1:0"])
            .args(live_args)
            .arg("--web-record-dir")
            .arg(dir.join("recordings"))
            .stdout(if live_args.contains(&"--json") { Stdio::piped() } else { Stdio::null() })
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut stderr = BufReader::new(live.0.stderr.take().unwrap());
    let mut line = String::new();
    let url = loop {
        line.clear();
        assert!(stderr.read_line(&mut line).unwrap() > 0, "live ended before serving the dashboard");
        if let Some(at) = line.find("http://") {
            break line[at..].split_whitespace().next().unwrap().to_string();
        }
    };
    Served { live, _sim: sim, url, stderr }
}

fn number(text: &str, what: &str) -> f64 {
    text.parse().unwrap_or_else(|_| panic!("#{what} shows {text:?}, not a number"))
}

/// Open the page in `browser` and wait until it shows live frames.
fn open_live(browser: &mut Browser, url: &str) -> Tab {
    let tab = browser.open(url);
    browser.wait_for(&tab, &["phase", "frames"], "the page shows live frames", Duration::from_secs(30), |t| {
        t[0] == "live" && t[1].parse::<u64>().is_ok_and(|n| n > 0)
    });
    tab
}

/// The page's latency figures: median, 99th percentile (ms) and frames measured.
fn latency(browser: &mut Browser, tab: &Tab) -> (f64, f64, u64) {
    let t = browser.wait_for(
        tab,
        &["latency-median", "latency-p99", "latency-n"],
        "the page measures its latency",
        Duration::from_secs(10),
        |t| t[2].parse::<u64>().is_ok_and(|n| n >= 10),
    );
    (number(&t[0], "latency-median"), number(&t[1], "latency-p99"), t[2].parse().unwrap())
}

#[test]
#[ignore = "needs Chromium (apt-get install chromium); run with --ignored, as .ci/run does"]
fn the_page_follows_the_session_and_its_button_reaches_it() {
    browser::require_chromium();
    let dir = temp_dir("web-browser");
    let mut served = serve(20, 1200, &["--json"], &dir);
    // The JSON lines, read on a thread so that `live` never blocks on a full pipe.
    let stdout = served.live.0.stdout.take().unwrap();
    let lines = std::thread::spawn(move || BufReader::new(stdout).lines().map_while(Result::ok).collect::<Vec<_>>());
    let mut browser = Browser::launch(&dir.join("chromium"), (1280, 720));
    let tab = open_live(&mut browser, &served.url);
    let ids = ["frames", "seq", "mean-x", "mean-y", "fps"];
    let first = browser.texts(&tab, &ids);
    let shown = [number(&first[2], "mean-x"), number(&first[3], "mean-y")];
    // The counters go up: frames and sequence, read again a little later.
    let later = browser.wait_for(&tab, &ids, "the counters go up", Duration::from_secs(10), |t| {
        t[0].parse::<u64>().ok() > first[0].parse().ok() && t[1].parse::<u64>().ok() > first[1].parse().ok()
    });
    assert!(number(&later[4], "fps") > 0.0, "the frame rate shows {}", later[4]);
    // The button: the session takes a new baseline, then goes live again.
    let pressed_after: u64 = later[1].parse().unwrap();
    // The baseline phase lasts 20 frames (1 s): a watcher in the page notes it however short.
    browser.eval(
        &tab,
        "(() => { const phase = document.getElementById('phase'); window.sawBaseline = false; \
         new MutationObserver(() => { if (phase.textContent.startsWith('taking the baseline')) window.sawBaseline = true; }) \
         .observe(phase, { childList: true, characterData: true, subtree: true }); \
         document.getElementById('rebaseline').click(); })()",
    );
    browser.wait_for(&tab, &["notice"], "the reply to New baseline", Duration::from_secs(10), |t| {
        t[0].contains("new baseline")
    });
    let deadline = Instant::now() + Duration::from_secs(10);
    while browser.eval(&tab, "window.sawBaseline") != Value::Bool(true) {
        assert!(Instant::now() < deadline, "the page never showed the new baseline");
        std::thread::sleep(Duration::from_millis(50));
    }
    browser.wait_for(&tab, &["phase"], "live after the new baseline", Duration::from_secs(20), |t| t[0] == "live");
    let (median, p99, n) = latency(&mut browser, &tab);
    eprintln!(
        "latency from the frame's hand-over to the page's drawing: median {median} ms, p99 {p99} ms ({n} frames)"
    );
    assert!(median.is_finite() && p99.is_finite() && (0.0..=p99).contains(&median), "{median} {p99}");
    drop(browser);
    // Ctrl-C: `live` stops cleanly and says why.
    let status = Command::new("kill").args(["-INT", &served.live.0.id().to_string()]).status().unwrap();
    assert!(status.success());
    let deadline = Instant::now() + Duration::from_secs(10);
    while served.live.0.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "live did not stop on Ctrl-C");
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(served.live.0.try_wait().unwrap().unwrap().success(), "live exits 0 on Ctrl-C");
    let mut rest = String::new();
    served.stderr.read_to_string(&mut rest).unwrap();
    assert!(rest.contains("Interrupted"), "{rest}");
    let frames: Vec<Value> = lines.join().unwrap().iter().map(|l| serde_json::from_str(l).unwrap()).collect();
    let frame = frames
        .iter()
        .find(|v| v["seq"].as_u64().map(|s| s.to_string()).as_ref() == Some(&first[1]))
        .unwrap_or_else(|| panic!("no JSON line for the page's frame {}", first[1]));
    for (axis, shown) in shown.iter().enumerate() {
        let json = frame["mean"][axis].as_f64().unwrap();
        assert!((json - shown).abs() <= 0.1, "axis {axis}: page {shown}, --json {json}");
    }
    // The session's own lines: live before the press, a baseline after it, then live again.
    let after: Vec<&Value> = frames.iter().filter(|v| v["seq"].as_u64().unwrap() > pressed_after).collect();
    let baseline_at = after.iter().position(|v| v["phase"] == "baseline").expect("--json shows the new baseline");
    assert!(after[baseline_at..].iter().any(|v| v["phase"] == "live"), "--json shows no live frame after the baseline");
    assert!(frames.iter().any(|v| v["phase"] == "live" && v["seq"].as_u64().unwrap() <= pressed_after));
}

/// CPU seconds of `live` (every thread) and of its dashboard thread over `window`.
fn cpu_over(pid: u32, window: Duration) -> (f64, f64) {
    let (all, server) = (cpu_seconds(pid), thread_cpu_seconds(pid, "dashboard"));
    std::thread::sleep(window);
    let s = window.as_secs_f64();
    ((cpu_seconds(pid) - all) / s, (thread_cpu_seconds(pid, "dashboard") - server) / s)
}

#[test]
#[ignore = "a measurement with Chromium, printed: run by name with --ignored --nocapture"]
fn dashboard_costs() {
    browser::require_chromium();
    let window = Duration::from_secs(10);
    let settle = Duration::from_secs(2);
    // The machine's load around the figures (a shared machine's other work shows here).
    let load = || std::fs::read_to_string("/proc/loadavg").unwrap_or_default().trim().to_string();
    eprintln!("load average at the start: {}", load());
    for rate in [20u32, 200] {
        let dir = temp_dir(&format!("web-costs-{rate}"));
        let served = serve(rate, rate * 400, &[], &dir);
        let pid = served.live.0.id();
        std::thread::sleep(settle);
        let mut cpu = vec![cpu_over(pid, window)];
        let mut browser = Browser::launch(&dir.join("chromium"), (1280, 720));
        let mut tabs = Vec::new();
        for _ in 0..2 {
            tabs.push(open_live(&mut browser, &served.url));
            std::thread::sleep(settle);
            cpu.push(cpu_over(pid, window));
        }
        for (pages, (all, server)) in cpu.iter().enumerate() {
            eprintln!(
                "{rate} Hz, {pages} page(s): live {:.1} % of a core, its dashboard thread {:.1} %",
                100.0 * all,
                100.0 * server
            );
        }
        for (i, tab) in tabs.iter().enumerate() {
            let shown = browser.eval(tab, "document.visibilityState");
            let (median, p99, n) = latency(&mut browser, tab);
            eprintln!("{rate} Hz, page {}: latency median {median} ms, p99 {p99} ms ({n} frames; {shown})", i + 1);
        }
        if rate == 200 {
            // A tab that stops reading (its scripts paused) and a socket that never reads.
            let before = rss_kib(pid);
            browser.pause(&tabs[1]);
            let addr = served.url.trim_start_matches("http://").trim_end_matches('/').to_string();
            let stream = TcpStream::connect(&addr).unwrap();
            let (_silent, _) = tungstenite::client(format!("ws://{addr}/ws").as_str(), stream).expect("handshake");
            let frames_before: u64 = browser.texts(&tabs[0], &["frames"])[0].parse().unwrap();
            let (mut most, mut every_10_s) = (before, Vec::new());
            for s in 1..=60 {
                std::thread::sleep(Duration::from_secs(1));
                let now = rss_kib(pid);
                most = most.max(now);
                if s % 10 == 0 {
                    every_10_s.push(now);
                }
            }
            let end = rss_kib(pid);
            browser.resume(&tabs[1]);
            let frames_after: u64 = browser.texts(&tabs[0], &["frames"])[0].parse().unwrap();
            assert!(frames_after > frames_before + 60 * u64::from(rate) / 2, "the reading page went on");
            let stalled_from: u64 = browser.texts(&tabs[1], &["frames"])[0].parse().unwrap();
            browser.wait_for(&tabs[1], &["frames"], "the paused page catches up", Duration::from_secs(10), |t| {
                t[0].parse::<u64>().is_ok_and(|n| n > frames_after && n > stalled_from)
            });
            eprintln!(
                "{rate} Hz, a tab paused and a socket unread for 60 s: live's RSS {before} KiB before, at most {most} KiB, {end} KiB at the end (every 10 s: {every_10_s:?} KiB)"
            );
        }
    }
    eprintln!("load average at the end: {}", load());
}

#[test]
#[ignore = "writes docs/dashboard.png and docs/dashboard-phone.png with Chromium: run by name with --ignored"]
fn dashboard_screenshots() {
    browser::require_chromium();
    let dir = temp_dir("web-shots");
    let served = serve(20, 2400, &[], &dir);
    let mut browser = Browser::launch(&dir.join("chromium"), (1280, 720));
    let tab = open_live(&mut browser, &served.url);
    // Some history for the plot and the trail.
    std::thread::sleep(Duration::from_secs(20));
    let docs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs");
    for (name, size, mobile, full) in [
        ("dashboard.png", (1280, 720), false, false),
        ("dashboard-phone.png", (390, 844), true, false),
        ("dashboard-phone-full.png", (390, 844), true, true),
    ] {
        let png = browser.screenshot(&tab, size, mobile, full);
        assert!(png.starts_with(b"\x89PNG"), "{name} is not a PNG");
        let path = if full { dir.join(name) } else { docs.join(name) };
        std::fs::write(&path, png).unwrap();
        eprintln!("wrote {}", path.display());
    }
    let overflow = browser.eval(&tab, "document.documentElement.scrollWidth > window.innerWidth");
    assert_eq!(overflow, Value::Bool(false), "the page is wider than a phone's screen");
}
