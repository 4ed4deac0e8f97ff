//! `ncasense swarm run --web`: the agents' estimates, as they arrive from the nodes, on the
//! dashboard's WebSocket (a client on 127.0.0.1): the hello offers no buttons, each snapshot
//! shows the observation printed for the same time (its mean, its counted agents, the truth),
//! a command is refused by name, and the page closes when the run ends.

mod common;

use std::io::{BufRead, BufReader, Read};
use std::net::TcpStream;
use std::process::Stdio;

use serde_json::Value;
use tungstenite::Message;

type Ws = tungstenite::WebSocket<TcpStream>;

/// The next text message as JSON; `None` once the server closed the socket.
fn read_json(ws: &mut Ws) -> Option<Value> {
    loop {
        match ws.read() {
            Ok(Message::Text(t)) => return Some(serde_json::from_str(&t).unwrap()),
            Ok(Message::Close(_)) | Err(_) => return None,
            Ok(_) => {}
        }
    }
}

#[test]
fn swarm_run_web_shows_the_agents_estimates_as_they_arrive() {
    let dir = common::temp_dir("swarm-web");
    let readings = dir.join("reading.txt");
    std::fs::write(&readings, "0 0 0 0  0 0 0 0  60 30 0 0  120 60 0 0\n").unwrap();
    let mut child = common::command()
        .args(["swarm", "run", "--model", &common::kit_arg("Calibrated.safetensors")])
        .args(["--readings", readings.to_str().unwrap(), "--transport", "inproc", "--truth", "-40,-40"])
        .args(["--duration", "3", "--every", "0.1", "--json", "--web", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (mut stderr, line) = dashboard_line(&mut child);
    let addr = line.split("http://").nth(1).unwrap().split('/').next().unwrap().to_string();
    let mut stdout = child.stdout.take().unwrap();
    let printed = std::thread::spawn(move || {
        let mut text = String::new();
        stdout.read_to_string(&mut text).unwrap();
        text
    });

    let (mut ws, _) = tungstenite::client(format!("ws://{addr}/ws").as_str(), TcpStream::connect(&addr).unwrap())
        .expect("WebSocket handshake");
    let hello = read_json(&mut ws).expect("a hello");
    assert_eq!((hello["type"].as_str(), hello["control"].as_bool()), (Some("hello"), Some(false)), "{hello}");
    assert_eq!((hello["board"]["rows"].as_u64(), hello["board"]["cols"].as_u64()), (Some(4), Some(4)));
    let command = r#"{"type":"command","id":7,"command":{"action":"rebaseline"}}"#;
    ws.send(Message::text(command)).unwrap();
    let (mut snapshots, mut reply) = (Vec::new(), None);
    while let Some(msg) = read_json(&mut ws) {
        match msg["type"].as_str() {
            Some("snapshot") => {
                if !msg["frame"].is_null() {
                    snapshots.push(msg);
                }
                // Drawn: the next one, please.
                let _ = ws.send(Message::text(r#"{"type":"ready"}"#));
            }
            Some("reply") => reply = Some(msg),
            _ => {}
        }
    }
    let status = child.wait().unwrap();
    let mut rest = String::new();
    stderr.read_to_string(&mut rest).unwrap();
    assert!(status.success(), "{rest}");
    let reply = reply.expect("the command was answered");
    assert_eq!((reply["id"].as_u64(), reply["ok"].as_bool()), (Some(7), Some(false)), "{reply}");
    assert!(reply["message"].as_str().unwrap().contains("takes no commands"), "{reply}");

    let observations: Vec<Value> =
        common::json_lines(printed.join().unwrap().as_bytes()).into_iter().filter(|l| l["t"].is_number()).collect();
    assert_eq!(observations.len(), 30);
    assert!(snapshots.len() >= 10, "the page saw {} of 30 observations", snapshots.len());
    for s in &snapshots {
        let t = s["t_s"].as_f64().unwrap();
        let o = observations
            .iter()
            .find(|o| (o["t"].as_f64().unwrap() - t).abs() < 6e-4)
            .unwrap_or_else(|| panic!("no printed observation at t = {t}"));
        let f = &s["frame"];
        for (k, key) in ["mean_x", "mean_y"].iter().enumerate() {
            let (shown, printed) = (f["mean"][k].as_f64().unwrap(), o[*key].as_f64().unwrap());
            assert!((shown - printed).abs() < 1e-3, "t = {t}: page {shown}, printed {printed}");
        }
        assert_eq!(f["estimates"].as_array().unwrap().len() as u64, o["agents"].as_u64().unwrap(), "t = {t}");
        assert_eq!(f["readings"], Value::Null, "readings stay on the nodes");
        assert_eq!(s["truth"], serde_json::json!([-40.0, -40.0]));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ctrl_c_ends_swarm_run_web_at_once() {
    use std::os::unix::process::CommandExt;
    let mut command = common::command();
    // SIGINT's default action for the child whatever the test inherited: a shell that starts
    // the tests in the background without job control hands them SIGINT ignored, and the
    // child would inherit that.
    // SAFETY: signal(2) is async-signal-safe, the one call between fork and exec here.
    unsafe {
        command.pre_exec(|| {
            libc::signal(libc::SIGINT, libc::SIG_DFL);
            Ok(())
        });
    }
    let mut child = command
        .args(["swarm", "run", "--model", &common::kit_arg("Calibrated.safetensors"), "--transport", "inproc"])
        .args(["--duration", "60", "--every", "0.5", "--json", "--web", "127.0.0.1:0"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (_stderr, _) = dashboard_line(&mut child); // stderr stays open until the end
    let sent = std::process::Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(sent.success());
    let started = std::time::Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > std::time::Duration::from_secs(20) {
            let _ = child.kill();
            panic!("swarm run --web did not end on Ctrl-C (a 60 s run)");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    assert!(!status.success(), "ended by the signal: {status:?}");
}

/// The child's stderr, read up to and including the line that names the dashboard's address.
fn dashboard_line(child: &mut std::process::Child) -> (BufReader<std::process::ChildStderr>, String) {
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    while !line.contains("dashboard at http://") {
        line.clear();
        assert!(stderr.read_line(&mut line).unwrap() > 0, "no dashboard address on stderr");
    }
    (stderr, line)
}
