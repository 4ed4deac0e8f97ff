//! Headless Chromium driven over its DevTools protocol (CDP) for the dashboard's browser tests:
//! pages opened in windows of their own, expressions evaluated in them (reading the DOM,
//! pressing a button), a page's scripts paused (a tab that stops reading its socket), and the
//! `/proc` figures of a process (CPU time, resident memory) that the measurements read.
//!
//! The protocol's JSON messages go over the WebSocket that Chromium prints on stderr
//! (`--remote-debugging-port=0`), one session per tab (`Target.attachToTarget` with
//! `flatten`), read with a timeout so that a browser that hangs fails the test.

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use tungstenite::{Message, WebSocket};

/// Debian's Chromium.
pub const CHROMIUM: &str = "/usr/bin/chromium";

/// The flags every headless run takes: no sandbox (containers), no GPU, nothing fetched from
/// the network besides the page.
pub const HEADLESS: &[&str] = &[
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
];

/// A headless Chromium and the protocol's socket to it; killed when dropped.
pub struct Browser {
    child: Child,
    ws: WebSocket<TcpStream>,
    next_id: u64,
}

/// A page in a window of its own: the protocol session attached to it.
#[derive(Clone, Debug)]
pub struct Tab {
    session: String,
}

/// Fail unless Chromium is installed (the tests that need it run only with `--ignored`).
pub fn require_chromium() {
    assert!(Path::new(CHROMIUM).exists(), "{CHROMIUM} is missing: apt-get install -y chromium");
}

impl Browser {
    /// Start Chromium with its profile in `user_dir` and windows of `width x height` pixels.
    pub fn launch(user_dir: &Path, (width, height): (u32, u32)) -> Browser {
        require_chromium();
        let mut child = Command::new(CHROMIUM)
            .args(HEADLESS)
            .arg("--remote-debugging-port=0")
            .arg(format!("--window-size={width},{height}"))
            .arg(format!("--user-data-dir={}", user_dir.display()))
            .arg("about:blank")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{CHROMIUM} could not be started: {e}"));
        let mut stderr = BufReader::new(child.stderr.take().expect("piped"));
        let mut line = String::new();
        let url = loop {
            line.clear();
            assert!(stderr.read_line(&mut line).unwrap_or(0) > 0, "Chromium ended before its DevTools socket");
            if let Some(at) = line.find("ws://") {
                break line[at..].trim().to_string();
            }
        };
        // Chromium goes on logging; read it so that it never blocks on a full pipe.
        std::thread::spawn(move || for _ in stderr.lines().map_while(Result::ok) {});
        let host = url["ws://".len()..].split('/').next().expect("ws://HOST:PORT/...");
        let stream = TcpStream::connect(host).unwrap_or_else(|e| panic!("DevTools socket {host}: {e}"));
        stream.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
        let (ws, _) = tungstenite::client(url.as_str(), stream).expect("DevTools handshake");
        Browser { child, ws, next_id: 1 }
    }

    /// Call `method` (of `tab`, or of the browser) and return its result; the events that
    /// arrive meanwhile are skipped.
    pub fn call(&mut self, tab: Option<&Tab>, method: &str, params: Value) -> Value {
        let id = self.next_id;
        self.next_id += 1;
        let mut message = json!({"id": id, "method": method, "params": params});
        if let Some(tab) = tab {
            message["sessionId"] = json!(tab.session);
        }
        self.ws.send(Message::text(message.to_string())).unwrap_or_else(|e| panic!("{method}: {e}"));
        loop {
            let Message::Text(text) = self.ws.read().unwrap_or_else(|e| panic!("{method}: no answer: {e}")) else {
                continue;
            };
            let v: Value = serde_json::from_str(&text).expect("DevTools sends JSON");
            if v["id"] == id {
                assert!(v.get("error").is_none(), "{method}: {}", v["error"]);
                return v["result"].clone();
            }
        }
    }

    /// Open `url` in a new window.
    pub fn open(&mut self, url: &str) -> Tab {
        let target = self.call(None, "Target.createTarget", json!({"url": url, "newWindow": true}));
        let target = target["targetId"].as_str().expect("a target id").to_string();
        let session = self.call(None, "Target.attachToTarget", json!({"targetId": target, "flatten": true}));
        Tab { session: session["sessionId"].as_str().expect("a session id").to_string() }
    }

    /// The value of the JavaScript `expression` in `tab` (JSON values only).
    pub fn eval(&mut self, tab: &Tab, expression: &str) -> Value {
        let r = self.call(Some(tab), "Runtime.evaluate", json!({"expression": expression, "returnByValue": true}));
        assert!(r.get("exceptionDetails").is_none(), "{expression}: {}", r["exceptionDetails"]);
        r["result"]["value"].clone()
    }

    /// The text of the elements with these ids in `tab`, read at one instant (empty for one
    /// that is not there, as before the page has loaded).
    pub fn texts(&mut self, tab: &Tab, ids: &[&str]) -> Vec<String> {
        let list = serde_json::to_string(ids).unwrap();
        let v = self.eval(tab, &format!("{list}.map((id) => document.getElementById(id)?.textContent ?? '')"));
        v.as_array().expect("a list").iter().map(|t| t.as_str().unwrap_or_default().to_string()).collect()
    }

    /// Read `ids` in `tab` until `done` accepts them, at most `timeout`; panics naming `what`.
    pub fn wait_for(
        &mut self,
        tab: &Tab,
        ids: &[&str],
        what: &str,
        timeout: Duration,
        done: impl Fn(&[String]) -> bool,
    ) -> Vec<String> {
        let deadline = Instant::now() + timeout;
        loop {
            let texts = self.texts(tab, ids);
            if done(&texts) {
                return texts;
            }
            assert!(Instant::now() < deadline, "{what}: the page still shows {ids:?} = {texts:?}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// A PNG of `tab` drawn `width x height` CSS pixels wide (`mobile`: as a phone lays the
    /// page out), after a moment for the page to lay itself out and draw again; with
    /// `full_page` the whole page's height, else the first screen.
    pub fn screenshot(&mut self, tab: &Tab, (width, height): (u32, u32), mobile: bool, full_page: bool) -> Vec<u8> {
        let metrics = json!({"width": width, "height": height, "deviceScaleFactor": 1, "mobile": mobile});
        self.call(Some(tab), "Emulation.setDeviceMetricsOverride", metrics);
        std::thread::sleep(Duration::from_millis(700));
        let shot = self.call(
            Some(tab),
            "Page.captureScreenshot",
            json!({"format": "png", "captureBeyondViewport": full_page}),
        );
        let text = shot["data"].as_str().expect("base64 PNG");
        data_encoding::BASE64.decode(text.as_bytes()).expect("valid base64")
    }

    /// Stop `tab`'s scripts at their next statement (the page then reads nothing from its
    /// socket and asks for no snapshot) until [`Browser::resume`].
    pub fn pause(&mut self, tab: &Tab) {
        self.call(Some(tab), "Debugger.enable", json!({}));
        self.call(Some(tab), "Debugger.pause", json!({}));
    }

    /// Let `tab`'s scripts go on.
    pub fn resume(&mut self, tab: &Tab) {
        self.call(Some(tab), "Debugger.resume", json!({}));
        self.call(Some(tab), "Debugger.disable", json!({}));
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// CPU time of process `pid` (every thread), seconds, from `/proc/PID/stat`.
pub fn cpu_seconds(pid: u32) -> f64 {
    stat_cpu(&format!("/proc/{pid}/stat"))
}

/// CPU time of the thread named `name` of process `pid`, seconds (`/proc/PID/task/*/stat`).
pub fn thread_cpu_seconds(pid: u32, name: &str) -> f64 {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).expect("the process is running");
    for task in tasks.map_while(Result::ok) {
        let comm = std::fs::read_to_string(task.path().join("comm")).unwrap_or_default();
        if comm.trim() == name {
            return stat_cpu(&task.path().join("stat").to_string_lossy());
        }
    }
    panic!("process {pid} has no thread named {name}");
}

/// utime + stime of a `stat` file, seconds (clock ticks of 1/100 s, Linux's USER_HZ).
fn stat_cpu(path: &str) -> f64 {
    let stat = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    // Fields after the command name (which may hold spaces) in parentheses: state is the 3rd
    // field of the file, utime and stime the 14th and 15th.
    let rest = &stat[stat.rfind(')').expect("(comm)") + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: u64 = fields[11].parse::<u64>().unwrap() + fields[12].parse::<u64>().unwrap();
    ticks as f64 / 100.0
}

/// Resident memory of process `pid`, KiB (`VmRSS` of `/proc/PID/status`).
pub fn rss_kib(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("the process is running");
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).expect("VmRSS");
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}
