//! The dashboard in a real browser: `device simulate` streams over a pseudo-terminal, `ncasense
//! live --web 127.0.0.1:0 --json` serves it, headless Chromium loads the page and its DOM must
//! show live values: a frame count > 0 and the same mean estimate as `--json` printed for the
//! frame the page shows (within 0.1 mm). Then Ctrl-C (SIGINT) stops `live` cleanly.
//!
//! Needs Chromium (`/usr/bin/chromium`, Debian's `chromium` package), so it runs only when
//! asked: `cargo test -p ncasense-cli --test web_browser -- --ignored` (as `.ci/run` does). Run
//! that way it fails, not skips, when Chromium is missing.

mod common;

use std::io::{BufRead, BufReader, Read};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{temp_dir, BIN};

const CHROMIUM: &str = "/usr/bin/chromium";

struct Killed(Child);
impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The text of the element with `id` in a dumped DOM.
fn element_text<'a>(dom: &'a str, id: &str) -> &'a str {
    let start = dom.find(&format!("id=\"{id}\"")).unwrap_or_else(|| panic!("no #{id} in the page"));
    let rest = &dom[start..];
    let open = rest.find('>').expect("tag end") + 1;
    let close = rest[open..].find('<').expect("element end");
    &rest[open..open + close]
}

#[test]
#[ignore = "needs Chromium (apt-get install chromium); run with --ignored, as .ci/run does"]
fn the_page_shows_the_live_estimate_of_the_json_lines() {
    assert!(std::path::Path::new(CHROMIUM).exists(), "{CHROMIUM} is missing: apt-get install -y chromium");
    let dir = temp_dir("web-browser");
    let mut sim = Killed(
        Command::new(BIN)
            .args(["device", "simulate", "--rate", "20", "--frames", "1200", "--seed", "3"])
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
            .args(["live", "--port", &pty, "--json", "--web", "127.0.0.1:0"])
            .arg("--web-record-dir")
            .arg(dir.join("recordings"))
            .stdout(Stdio::piped())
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
    // The JSON lines, read on a thread so that `live` never blocks on a full pipe.
    let stdout = live.0.stdout.take().unwrap();
    let lines = std::thread::spawn(move || BufReader::new(stdout).lines().map_while(Result::ok).collect::<Vec<_>>());
    // Past the 20-frame baseline before the page is loaded.
    std::thread::sleep(Duration::from_secs(3));
    let started = Instant::now();
    let out = Command::new(CHROMIUM)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--virtual-time-budget=3000",
            "--dump-dom",
        ])
        .arg(format!("--user-data-dir={}", dir.join("chromium").display()))
        .arg(&url)
        .output()
        .unwrap_or_else(|e| panic!("{CHROMIUM} could not be started: {e}"));
    assert!(out.status.success(), "chromium failed: {}", String::from_utf8_lossy(&out.stderr));
    let dom = String::from_utf8_lossy(&out.stdout).to_string();
    eprintln!("chromium took {:.1} s", started.elapsed().as_secs_f64());
    let frames: u64 = element_text(&dom, "frames").parse().expect("#frames is a number");
    assert!(frames > 0, "the page shows no frame");
    assert_eq!(element_text(&dom, "phase"), "live");
    let seq = element_text(&dom, "seq").to_string();
    let shown = [element_text(&dom, "mean-x"), element_text(&dom, "mean-y")].map(|v| v.parse::<f64>().expect("a mean"));
    // Ctrl-C: `live` stops cleanly and says why.
    let status = Command::new("kill").args(["-INT", &live.0.id().to_string()]).status().unwrap();
    assert!(status.success());
    let deadline = Instant::now() + Duration::from_secs(10);
    while live.0.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "live did not stop on Ctrl-C");
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(live.0.try_wait().unwrap().unwrap().success(), "live exits 0 on Ctrl-C");
    let mut rest = String::new();
    stderr.read_to_string(&mut rest).unwrap();
    assert!(rest.contains("Interrupted"), "{rest}");
    let lines = lines.join().unwrap();
    let frame = lines
        .iter()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .find(|v| v["seq"].to_string() == seq)
        .unwrap_or_else(|| panic!("no JSON line for the page's frame {seq}"));
    for (axis, shown) in shown.iter().enumerate() {
        let json = frame["mean"][axis].as_f64().unwrap();
        assert!((json - shown).abs() <= 0.1, "axis {axis}: page {shown}, --json {json}");
    }
}
