//! The byte link to a board: a serial port (a USB serial device, or the simulator's
//! pseudo-terminal) read on its own thread that survives unplugging, and the simulator's side
//! of a pseudo-terminal pair.
//!
//! [`spawn_reader`] opens the port and forwards every chunk of bytes as a [`LinkEvent`]. When
//! the port cannot be opened or vanishes (unplugged, simulator stopped) it reports why and tries
//! again every [`RETRY_INTERVAL`] until told to stop, so a live view outlives a loose cable. A
//! path naming a regular file is read once to its end instead (replaying a capture).
//!
//! Serial ports are opened through `serialport` built without libudev: no system library is
//! needed, and port listing scans sysfs.

use std::io::Read;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use serialport::{SerialPort, TTYPort};

/// How long the reader waits before trying a vanished port again.
pub const RETRY_INTERVAL: Duration = Duration::from_millis(1000);
/// How long one read waits for bytes.
const READ_TIMEOUT: Duration = Duration::from_millis(50);

/// Why a link could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The pseudo-terminal pair could not be created.
    #[error("cannot open a pseudo-terminal: {0}")]
    Pty(String),
    /// The slave side of the pseudo-terminal has no path.
    #[error("the pseudo-terminal has no device path")]
    NoPtyPath,
}

/// What the reader thread reports.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LinkEvent {
    /// The port is open (the message names it).
    Connected(String),
    /// Bytes arrived.
    Data(Vec<u8>),
    /// The port could not be opened or was lost; the reader will retry (unless it is a file).
    Lost(String),
    /// A replayed file was read to its end; the reader has stopped.
    EndOfFile,
}

/// Open `path` as a serial port at `baud` (ignored by USB serial and pseudo-terminals) in raw
/// mode, without exclusive locking quirks, and drop any stale input.
pub fn open_serial(path: &str, baud: u32) -> Result<Box<dyn SerialPort>, serialport::Error> {
    let port = serialport::new(path, baud).timeout(READ_TIMEOUT).open()?;
    // Bytes queued before we opened belong to nobody (a pty buffers while no one reads).
    let _ = port.clear(serialport::ClearBuffer::Input);
    Ok(port)
}

/// Serial ports the system lists (names only).
pub fn available_ports() -> Vec<String> {
    serialport::available_ports().map(|v| v.into_iter().map(|p| p.port_name).collect()).unwrap_or_default()
}

/// Start the reader thread for `path`; it runs until `stop` is set (or a file ends).
pub fn spawn_reader(path: String, baud: u32, events: Sender<LinkEvent>, stop: Arc<AtomicBool>) -> JoinHandle<()> {
    std::thread::spawn(move || {
        if std::fs::metadata(&path).map(|m| m.is_file()).unwrap_or(false) {
            replay_file(&path, &events, &stop);
            return;
        }
        let mut last_failure = String::new();
        while !stop.load(Ordering::Relaxed) {
            match open_serial(&path, baud) {
                Ok(mut port) => {
                    last_failure.clear();
                    if events.send(LinkEvent::Connected(path.clone())).is_err() {
                        return;
                    }
                    let why = pump(&mut *port, &events, &stop);
                    match why {
                        None => return,
                        Some(why) => {
                            let _ = events.send(LinkEvent::Lost(format!("{path}: {why}; retrying")));
                        }
                    }
                }
                Err(e) => {
                    let msg = format!("cannot open {path}: {e}; retrying every {} s", RETRY_INTERVAL.as_secs_f32());
                    // Say it once per distinct failure, not every second.
                    if msg != last_failure {
                        if events.send(LinkEvent::Lost(msg.clone())).is_err() {
                            return;
                        }
                        last_failure = msg;
                    }
                }
            }
            sleep_unless_stopped(RETRY_INTERVAL, &stop);
        }
    })
}

/// Forward bytes until the port fails (returns why) or `stop` is set / the receiver is gone
/// (returns `None`).
fn pump(port: &mut dyn SerialPort, events: &Sender<LinkEvent>, stop: &AtomicBool) -> Option<String> {
    let mut buf = vec![0u8; 4096];
    while !stop.load(Ordering::Relaxed) {
        match port.read(&mut buf) {
            Ok(0) => return Some("the port closed".into()),
            Ok(n) => {
                if events.send(LinkEvent::Data(buf[..n].to_vec())).is_err() {
                    return None;
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut || e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Some(format!("the port vanished ({e})")),
        }
    }
    None
}

fn replay_file(path: &str, events: &Sender<LinkEvent>, stop: &AtomicBool) {
    let mut file = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) => {
            let _ = events.send(LinkEvent::Lost(format!("cannot open {path}: {e}")));
            let _ = events.send(LinkEvent::EndOfFile);
            return;
        }
    };
    let _ = events.send(LinkEvent::Connected(format!("{path} (file)")));
    let mut buf = vec![0u8; 4096];
    while !stop.load(Ordering::Relaxed) {
        match file.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => {
                if events.send(LinkEvent::Data(buf[..n].to_vec())).is_err() {
                    return;
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => {
                let _ = events.send(LinkEvent::Lost(format!("{path}: {e}")));
                break;
            }
        }
    }
    let _ = events.send(LinkEvent::EndOfFile);
}

fn sleep_unless_stopped(total: Duration, stop: &AtomicBool) {
    let step = Duration::from_millis(50);
    let mut slept = Duration::ZERO;
    while slept < total && !stop.load(Ordering::Relaxed) {
        std::thread::sleep(step);
        slept += step;
    }
}

/// The simulator's end of a pseudo-terminal: it writes to the master; readers open
/// [`PtySender::path`] like any serial port.
pub struct PtySender {
    master: TTYPort,
    // Held open so that the terminal stays up while no reader is attached, and to flush what
    // nobody read.
    slave: TTYPort,
    path: String,
}

impl PtySender {
    /// Create the pair (the slave side in raw mode).
    pub fn open() -> Result<PtySender, LinkError> {
        let (mut master, slave) = TTYPort::pair().map_err(|e| LinkError::Pty(e.to_string()))?;
        let path = slave.name().ok_or(LinkError::NoPtyPath)?;
        master.set_timeout(Duration::from_millis(20)).map_err(|e| LinkError::Pty(e.to_string()))?;
        Ok(PtySender { master, slave, path })
    }

    /// The device path readers open (e.g. `/dev/pts/7`).
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Send `bytes`. Returns `false` when the terminal's buffer was full (no reader is
    /// draining it): the unread backlog is then discarded so a reader that attaches later
    /// gets fresh frames, and this frame is lost.
    pub fn send(&mut self, bytes: &[u8]) -> std::io::Result<bool> {
        use std::io::Write;
        let mut at = 0;
        while at < bytes.len() {
            match self.master.write(&bytes[at..]) {
                Ok(n) => at += n,
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut || e.kind() == std::io::ErrorKind::WouldBlock => {
                    let _ = self.slave.clear(serialport::ClearBuffer::Input);
                    return Ok(false);
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc;

    fn collect_until(rx: &mpsc::Receiver<LinkEvent>, want: usize) -> (Vec<u8>, Vec<LinkEvent>) {
        let mut data = Vec::new();
        let mut other = Vec::new();
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        while data.len() < want && std::time::Instant::now() < deadline {
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(LinkEvent::Data(d)) => data.extend(d),
                Ok(e) => other.push(e),
                Err(_) => {}
            }
        }
        (data, other)
    }

    #[test]
    fn bytes_cross_the_pty_and_a_vanished_port_is_reported() {
        let mut pty = PtySender::open().unwrap();
        let (tx, rx) = mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let reader = spawn_reader(pty.path().to_string(), 115_200, tx, stop.clone());
        // Wait for the reader to attach, then send every byte value (raw mode: no translation).
        assert!(matches!(rx.recv_timeout(Duration::from_secs(5)), Ok(LinkEvent::Connected(_))));
        let sent: Vec<u8> = (0..=255u8).chain(0..=255u8).collect();
        assert!(pty.send(&sent).unwrap());
        let (got, _) = collect_until(&rx, sent.len());
        assert_eq!(got, sent);
        drop(pty);
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        let mut lost = None;
        while lost.is_none() && std::time::Instant::now() < deadline {
            if let Ok(LinkEvent::Lost(m)) = rx.recv_timeout(Duration::from_millis(100)) {
                lost = Some(m);
            }
        }
        assert!(lost.is_some(), "the reader must notice the pty is gone");
        stop.store(true, Ordering::Relaxed);
        reader.join().unwrap();
    }

    #[test]
    fn missing_port_is_reported_and_files_are_replayed() {
        let (tx, rx) = mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let reader = spawn_reader("/dev/ncasense-no-such-port".into(), 115_200, tx, stop.clone());
        match rx.recv_timeout(Duration::from_secs(5)) {
            Ok(LinkEvent::Lost(m)) => assert!(m.contains("cannot open /dev/ncasense-no-such-port"), "{m}"),
            other => panic!("{other:?}"),
        }
        stop.store(true, Ordering::Relaxed);
        reader.join().unwrap();

        let path = std::env::temp_dir().join(format!("ncasense-link-{}.bin", std::process::id()));
        std::fs::write(&path, b"hello").unwrap();
        let (tx, rx) = mpsc::channel();
        let reader = spawn_reader(path.display().to_string(), 0, tx, Arc::new(AtomicBool::new(false)));
        reader.join().unwrap();
        let events: Vec<LinkEvent> = rx.try_iter().collect();
        assert!(events.contains(&LinkEvent::Data(b"hello".to_vec())) && events.last() == Some(&LinkEvent::EndOfFile));
        std::fs::remove_file(path).unwrap();
    }
}
