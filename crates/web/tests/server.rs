//! The dashboard server on 127.0.0.1 (port 0) with a WebSocket client: the hello and the
//! snapshots' JSON fields, commands round-tripping to the live loop, refused commands, a slow
//! page that costs no memory and gets the newest frame, several pages at once, the origin
//! check, the access token and the shutdown.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use ncasense_device::session::{FrameUpdate, Phase, StreamStats};
use ncasense_web::{BoardDrawing, Command, DashboardServer, Hello, ServerConfig, Snapshot};
use serde_json::Value;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

fn hello() -> Hello {
    Hello {
        board: BoardDrawing::paper(4, 4),
        source: "test".into(),
        model: "untrained".into(),
        unit: "g".into(),
        replay: false,
        control: true,
    }
}

fn start(token: Option<&str>, public_view: bool) -> DashboardServer {
    DashboardServer::start(ServerConfig {
        addr: "127.0.0.1:0".parse().unwrap(),
        hello: hello(),
        token: token.map(str::to_string),
        public_view,
        catch_ctrl_c: false,
    })
    .unwrap()
}

fn snapshot(frames: u64, coils: usize) -> Snapshot {
    let frame = FrameUpdate {
        seq: frames as u32,
        timestamp_us: 50_000 * frames as u32,
        phase: Phase::Live,
        codes: vec![1_000_000; coils],
        flags: vec![0; coils],
        readings: Some(vec![1.5; coils]),
        estimates: vec![[1.0, -2.0]; coils],
        mean: [1.0, -2.0],
        spread: 0.0,
        radius90: None,
        fps: 20.0,
        dropped: 0,
        stats: Default::default(),
    };
    Snapshot {
        frames,
        t_s: frames as f64 / 20.0,
        frame: Some(frame),
        stats: StreamStats { frames, crc_errors: 3, ..Default::default() },
        truth: Some([0.5, 0.5]),
        recording: None,
        status: "connected".into(),
        replay: None,
    }
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap()
}

async fn connect(addr: SocketAddr, query: &str) -> Ws {
    tokio_tungstenite::connect_async(format!("ws://{addr}/ws{query}")).await.expect("connect").0
}

async fn next_json(ws: &mut Ws) -> Value {
    loop {
        let msg = tokio::time::timeout(Duration::from_secs(5), ws.next()).await.expect("a message in time");
        match msg.expect("socket open").expect("no error") {
            Message::Text(t) => return serde_json::from_str(&t).unwrap(),
            Message::Close(_) => panic!("closed"),
            _ => {}
        }
    }
}

async fn send(ws: &mut Ws, value: Value) {
    ws.send(Message::Text(value.to_string().into())).await.unwrap();
}

/// Answer the commands that reach the loop (as `drive` does) for `for_how_long`.
fn answer_commands(server: &DashboardServer, for_how_long: Duration) -> Vec<Command> {
    let mut seen = Vec::new();
    let until = Instant::now() + for_how_long;
    while Instant::now() < until {
        while let Some(pending) = server.next_command() {
            seen.push(pending.command.clone());
            pending.done("done");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    seen
}

#[test]
fn pages_get_the_hello_and_snapshots_with_the_expected_fields() {
    let server = start(None, false);
    let rt = runtime();
    let addr = server.local_addr();
    assert_ne!(addr.port(), 0);
    rt.block_on(async {
        let mut ws = connect(addr, "").await;
        let h = next_json(&mut ws).await;
        assert_eq!(h["type"], "hello");
        assert_eq!(h["board"]["rows"], 4);
        assert_eq!(h["board"]["pitch_mm"], 37.5);
        assert_eq!(h["control"], true);
        // The waiting placeholder until a frame is published.
        assert_eq!(next_json(&mut ws).await["type"], "waiting");
        send(&mut ws, serde_json::json!({"type": "ready"})).await;
        server.publish(&snapshot(7, 16));
        let s = next_json(&mut ws).await;
        assert_eq!(s["type"], "snapshot");
        assert_eq!(s["frames"], 7);
        assert_eq!(s["frame"]["seq"], 7);
        assert_eq!(s["frame"]["mean"], serde_json::json!([1.0, -2.0]));
        assert_eq!(s["frame"]["estimates"].as_array().unwrap().len(), 16);
        assert_eq!(s["frame"]["readings"].as_array().unwrap().len(), 16);
        assert_eq!(s["stats"]["crc_errors"], 3);
        for field in ["dropped", "malformed", "resyncs", "flagged"] {
            assert!(s["stats"][field].is_u64(), "{field}");
        }
        assert_eq!(s["truth"], serde_json::json!([0.5, 0.5]));
        assert!(s["decoded_unix_ms"].is_null(), "no hand-over time given");
        // With the time the frame was handed over, in ms since the Unix epoch (the page's
        // latency is measured from it).
        send(&mut ws, serde_json::json!({"type": "ready"})).await;
        let at = std::time::UNIX_EPOCH + Duration::from_micros(1_700_000_000_123_456);
        server.publish_decoded(&snapshot(8, 16), Some(at));
        let s = next_json(&mut ws).await;
        assert_eq!(s["frames"], 8);
        let ms = s["decoded_unix_ms"].as_f64().unwrap();
        assert!((ms - 1_700_000_000_123.456).abs() < 1e-3, "{ms}");
    });
}

#[test]
fn commands_round_trip_and_bad_ones_are_refused_with_the_reason() {
    let server = start(None, false);
    let rt = runtime();
    let addr = server.local_addr();
    let client = std::thread::spawn(move || {
        runtime().block_on(async {
            let mut ws = connect(addr, "").await;
            next_json(&mut ws).await; // hello
            next_json(&mut ws).await; // waiting
            send(&mut ws, serde_json::json!({"type": "command", "id": 5, "command": {"action": "rebaseline"}})).await;
            let mut replies = Vec::new();
            let bad = serde_json::json!({"type": "command", "id": 6, "command":
                {"action": "start_recording", "object": "A", "x_mm": 500.0, "y_mm": 0.0}});
            send(&mut ws, bad).await;
            send(&mut ws, serde_json::json!({"type": "command", "id": 7, "command": {"action": "pause"}})).await;
            send(&mut ws, serde_json::json!({"type": "nonsense"})).await;
            while replies.len() < 4 {
                let m = next_json(&mut ws).await;
                if m["type"] == "reply" {
                    replies.push(m);
                }
            }
            replies
        })
    });
    let seen = answer_commands(&server, Duration::from_millis(1500));
    let replies = client.join().unwrap();
    assert_eq!(seen, vec![Command::Rebaseline], "only the valid command reaches the loop");
    let by_id = |id: u64| replies.iter().find(|r| r["id"] == id).unwrap_or_else(|| panic!("reply {id}: {replies:?}"));
    assert_eq!(by_id(5)["ok"], true);
    assert_eq!(by_id(5)["message"], "done");
    assert_eq!(by_id(6)["ok"], false);
    assert!(by_id(6)["message"].as_str().unwrap().contains("on the board"), "{}", by_id(6));
    assert!(by_id(7)["message"].as_str().unwrap().contains("replay"));
    assert!(by_id(0)["message"].as_str().unwrap().contains("not understood"));
    drop(rt);
}

/// Resident memory of this process, bytes (Linux).
fn rss_bytes() -> u64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap();
    let pages: u64 = statm.split_whitespace().nth(1).unwrap().parse().unwrap();
    pages * 4096
}

#[test]
fn a_page_that_stops_reading_costs_no_memory_and_then_gets_the_newest_frame() {
    let server = start(None, false);
    let rt = runtime();
    let addr = server.local_addr();
    rt.block_on(async {
        let mut slow = connect(addr, "").await;
        let mut other = connect(addr, "").await;
        for ws in [&mut slow, &mut other] {
            assert_eq!(next_json(ws).await["type"], "hello");
        }
        // 20,000 frames of a 255-coil board (each snapshot about 12 kB: 240 MB if queued)
        // while the slow page never says it is ready.
        let before = rss_bytes();
        let last = 20_000;
        for n in 1..=last {
            server.publish(&snapshot(n, 255));
            if n % 2_000 == 0 {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
        let grown = rss_bytes().saturating_sub(before);
        assert!(grown < 40 << 20, "memory grew by {} MB", grown >> 20);
        // What it was sent before it stopped asking: at most the credit (the placeholder and one).
        let mut got = Vec::new();
        while let Ok(Some(Ok(Message::Text(t)))) = tokio::time::timeout(Duration::from_millis(300), slow.next()).await {
            got.push(serde_json::from_str::<Value>(&t).unwrap());
        }
        assert!(got.len() <= ncasense_web::server::PAGE_CREDIT as usize, "{} sent without asking", got.len());
        send(&mut slow, serde_json::json!({"type": "ready"})).await;
        let newest = loop {
            let m = next_json(&mut slow).await;
            if m["type"] == "snapshot" && m["frames"] == last {
                break m;
            }
            send(&mut slow, serde_json::json!({"type": "ready"})).await;
        };
        assert_eq!(newest["frame"]["seq"], last);
        // The other page is served too.
        send(&mut other, serde_json::json!({"type": "ready"})).await;
        send(&mut other, serde_json::json!({"type": "ready"})).await;
        let mut frames = 0;
        while frames != last {
            let m = next_json(&mut other).await;
            frames = m["frames"].as_u64().unwrap_or(0);
            send(&mut other, serde_json::json!({"type": "ready"})).await;
        }
    });
}

#[test]
fn sockets_from_another_site_are_refused() {
    let server = start(None, false);
    let rt = runtime();
    let addr = server.local_addr();
    rt.block_on(async {
        let mut request = format!("ws://{addr}/ws").into_client_request().unwrap();
        request.headers_mut().insert("Origin", "http://evil.example".parse().unwrap());
        let err = tokio_tungstenite::connect_async(request).await.expect_err("refused");
        assert!(err.to_string().contains("403"), "{err}");
        let mut request = format!("ws://{addr}/ws").into_client_request().unwrap();
        request.headers_mut().insert("Origin", format!("http://{addr}").parse().unwrap());
        assert!(tokio_tungstenite::connect_async(request).await.is_ok());
    });
}

#[test]
fn with_a_token_commands_need_it_and_viewing_needs_public_view() {
    let rt = runtime();
    let closed = start(Some("s3cret"), false);
    let addr = closed.local_addr();
    rt.block_on(async {
        let err = tokio_tungstenite::connect_async(format!("ws://{addr}/ws")).await.expect_err("no token");
        assert!(err.to_string().contains("401"), "{err}");
        let err = tokio_tungstenite::connect_async(format!("ws://{addr}/ws?token=wrong")).await.expect_err("bad token");
        assert!(err.to_string().contains("401"), "{err}");
        let mut ws = connect(addr, "?token=s3cret").await;
        assert_eq!(next_json(&mut ws).await["control"], true);
    });
    let public = start(Some("s3cret"), true);
    let addr = public.local_addr();
    rt.block_on(async {
        let mut ws = connect(addr, "").await;
        assert_eq!(next_json(&mut ws).await["control"], false);
        send(&mut ws, serde_json::json!({"type": "command", "id": 1, "command": {"action": "rebaseline"}})).await;
        let reply = loop {
            let m = next_json(&mut ws).await;
            if m["type"] == "reply" {
                break m;
            }
        };
        assert_eq!(reply["ok"], false);
        assert!(reply["message"].as_str().unwrap().contains("token"));
    });
    assert!(public.next_command().is_none(), "a read-only page's command never reaches the loop");
}

#[test]
fn the_page_and_its_assets_are_served_with_security_headers() {
    let server = start(None, false);
    let addr = server.local_addr();
    for (path, kind, needle) in [
        ("/", "text/html", "dashboard.js"),
        ("/dashboard.js", "text/javascript", "WebSocket"),
        ("/dashboard.css", "text/css", "@media"),
    ] {
        use std::io::{Read, Write};
        let mut s = std::net::TcpStream::connect(addr).unwrap();
        write!(s, "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").unwrap();
        let mut text = String::new();
        s.read_to_string(&mut text).unwrap();
        let lower = text.to_ascii_lowercase();
        assert!(text.starts_with("HTTP/1.1 200"), "{path}: {text}");
        assert!(lower.contains(&format!("content-type: {kind}")), "{path}");
        assert!(lower.contains("content-security-policy: default-src 'none'"), "{path}");
        assert!(lower.contains("x-frame-options: deny"), "{path}");
        assert!(text.contains(needle), "{path}");
        // Offline: nothing is loaded from another host.
        assert!(!text.contains("https://") && !text.contains("http://"), "{path} names another host");
    }
}

#[test]
fn shutdown_closes_the_pages_and_the_port() {
    let server = start(None, false);
    let addr = server.local_addr();
    let rt = runtime();
    rt.block_on(async {
        let mut ws = connect(addr, "").await;
        next_json(&mut ws).await;
        std::thread::spawn(move || server.shutdown()).join().unwrap();
        let end = tokio::time::timeout(Duration::from_secs(5), async {
            loop {
                match ws.next().await {
                    None | Some(Err(_)) | Some(Ok(Message::Close(_))) => return,
                    Some(Ok(_)) => {}
                }
            }
        })
        .await;
        assert!(end.is_ok(), "the page's socket was closed");
    });
    assert!(std::net::TcpStream::connect(addr).is_err(), "nothing listens any more");
}
