//! The byte link to a board: a serial port (a USB serial device, or the simulator's
//! pseudo-terminal) read on its own thread that survives unplugging, and the simulator's side
//! of a pseudo-terminal pair.
//!
//! [`spawn_reader`] opens the port and forwards every chunk of bytes as a [`LinkEvent`] over a
//! bounded queue ([`link_channel`], [`LINK_QUEUE_CHUNKS`] chunks of at most [`READ_CHUNK`]
//! bytes): when the consumer falls behind, the reader waits, the port's own buffer fills and the
//! sender is held back, so a fast sender never grows this process. When the port does not exist
//! (yet), or vanishes (unplugged, simulator stopped), the reader says so and waits for it,
//! trying again every [`RETRY_INTERVAL`] until told to stop, so a live view outlives a loose
//! cable. A path that can never become a port (a directory, a device that is not a terminal
//! such as `/dev/null`, a file it may not open) ends the reader with [`LinkEvent::Failed`]. A
//! path naming a regular file is read once to its end instead (replaying a capture).
//!
//! Serial ports are opened through `serialport` built without libudev: no system library is
//! needed, and port listing scans sysfs.

use std::io::{IsTerminal, Read};
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use serialport::{SerialPort, TTYPort};

/// How long the reader waits before trying a vanished port again.
pub const RETRY_INTERVAL: Duration = Duration::from_millis(1000);
/// How long one read waits for bytes.
const READ_TIMEOUT: Duration = Duration::from_millis(50);
/// The most bytes one [`LinkEvent::Data`] carries (one read of the port).
pub const READ_CHUNK: usize = 4096;
/// The most events queued between the reader thread and its consumer (so at most
/// `LINK_QUEUE_CHUNKS * READ_CHUNK` bytes, 256 KiB, wait in memory); past it the reader waits.
pub const LINK_QUEUE_CHUNKS: usize = 64;

/// Why a link could not be set up, or why a path can never be a board's port.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LinkError {
    /// The pseudo-terminal pair could not be created.
    #[error("cannot open a pseudo-terminal: {0}")]
    Pty(String),
    /// The slave side of the pseudo-terminal has no path.
    #[error("the pseudo-terminal has no device path")]
    NoPtyPath,
    /// Nothing exists at the path (a USB port not plugged in, a simulator not started).
    #[error(
        "{path} does not exist: plug the board in (or start `ncasense device simulate`) and give the path it gets"
    )]
    Missing {
        /// The path given.
        path: String,
    },
    /// The path exists but is no serial port, terminal or capture file.
    #[error("{path} is {what}; a board's port is a serial port or a terminal (or a capture file to replay)")]
    NotAPort {
        /// The path given.
        path: String,
        /// What it is ("a directory", "a device that is not a terminal", ...).
        what: &'static str,
    },
    /// The path may not be opened by this user.
    #[error("{path}: permission denied (on Linux, serial ports usually need the `dialout` group)")]
    PermissionDenied {
        /// The path given.
        path: String,
    },
    /// The path cannot be looked up or opened for another lasting reason.
    #[error("cannot open {path}: {reason}")]
    Open {
        /// The path given.
        path: String,
        /// The system's reason.
        reason: String,
    },
}

/// What a port's path names, as far as the reader cares.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PortPath {
    /// A terminal or serial device: opened as a port.
    Device,
    /// A regular file: a capture, replayed once.
    File,
    /// Nothing (yet): a port that may appear.
    Missing,
}

/// What the reader thread reports.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LinkEvent {
    /// The port is open (the message names it).
    Connected(String),
    /// Bytes arrived (at most [`READ_CHUNK`]).
    Data(Vec<u8>),
    /// The port could not be opened (yet) or was lost; the reader waits and retries (unless it
    /// is a file).
    Lost(String),
    /// The path can never be read as a port (see [`LinkError`]); the reader has stopped.
    Failed(LinkError),
    /// A replayed file was read to its end; the reader has stopped.
    EndOfFile,
}

/// The bounded queue a reader sends on (see the module docs).
pub fn link_channel() -> (SyncSender<LinkEvent>, Receiver<LinkEvent>) {
    mpsc::sync_channel(LINK_QUEUE_CHUNKS)
}

/// What `path` names: a port to open, a capture file, nothing yet; or why it can never be
/// read as a port (a directory, a device that is not a terminal, no permission). A character
/// device is opened once, non-blocking and without becoming the controlling terminal, to ask
/// whether it is a terminal.
pub fn probe_port(path: &str) -> Result<PortPath, LinkError> {
    probe(path, true)
}

/// [`probe_port`]; with `ask_terminal` false a character device is taken for a port unopened
/// (the reader then learns more from opening it as one).
fn probe(path: &str, ask_terminal: bool) -> Result<PortPath, LinkError> {
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(PortPath::Missing),
        Err(e) => return Err(lasting_io_error(path, &e)),
    };
    let kind = meta.file_type();
    if kind.is_file() {
        return Ok(PortPath::File);
    }
    let what = if kind.is_dir() {
        "a directory"
    } else if kind.is_fifo() {
        "a named pipe"
    } else if kind.is_socket() {
        "a socket"
    } else if kind.is_block_device() {
        "a block device"
    } else if kind.is_char_device() {
        if !ask_terminal {
            return Ok(PortPath::Device);
        }
        let opened = std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK).open(path);
        match opened {
            Ok(f) if f.is_terminal() => return Ok(PortPath::Device),
            Ok(_) => "a device that is not a terminal",
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(PortPath::Missing),
            Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => {
                return Err(LinkError::PermissionDenied { path: path.to_string() })
            }
            // Busy, or gone between the look-up and the open: a port that may come back.
            Err(_) => return Ok(PortPath::Device),
        }
    } else {
        "neither a file nor a device"
    };
    Err(LinkError::NotAPort { path: path.to_string(), what })
}

fn lasting_io_error(path: &str, e: &std::io::Error) -> LinkError {
    if e.kind() == std::io::ErrorKind::PermissionDenied {
        LinkError::PermissionDenied { path: path.to_string() }
    } else {
        LinkError::Open { path: path.to_string(), reason: e.to_string() }
    }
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

/// Send `event`, waiting while the queue is full; `false` when the receiver is gone or `stop`
/// was set meanwhile.
fn send(events: &SyncSender<LinkEvent>, mut event: LinkEvent, stop: &AtomicBool) -> bool {
    loop {
        match events.try_send(event) {
            Ok(()) => return true,
            Err(TrySendError::Disconnected(_)) => return false,
            Err(TrySendError::Full(back)) => {
                if stop.load(Ordering::Relaxed) {
                    return false;
                }
                event = back;
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }
}

/// Start the reader thread for `path`; it runs until `stop` is set, a file ends, or the path
/// turns out never to be a port ([`LinkEvent::Failed`]).
pub fn spawn_reader(path: String, baud: u32, events: SyncSender<LinkEvent>, stop: Arc<AtomicBool>) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let mut last_failure = String::new();
        while !stop.load(Ordering::Relaxed) {
            let retry = match probe(&path, false) {
                Err(e) => {
                    let _ = send(&events, LinkEvent::Failed(e), &stop);
                    return;
                }
                Ok(PortPath::File) => {
                    replay_file(&path, &events, &stop);
                    return;
                }
                Ok(PortPath::Missing) => format!(
                    "{path} does not exist (yet); waiting for it to appear (checking every {} s)",
                    RETRY_INTERVAL.as_secs_f32()
                ),
                Ok(PortPath::Device) => match open_serial(&path, baud) {
                    Ok(mut port) => {
                        last_failure.clear();
                        if !send(&events, LinkEvent::Connected(path.clone()), &stop) {
                            return;
                        }
                        match pump(&mut *port, &events, &stop) {
                            None => return,
                            Some(why) => format!("{path}: {why}; waiting for it to come back"),
                        }
                    }
                    Err(e) if e.kind() == serialport::ErrorKind::Io(std::io::ErrorKind::PermissionDenied) => {
                        let _ = send(&events, LinkEvent::Failed(LinkError::PermissionDenied { path }), &stop);
                        return;
                    }
                    Err(e) => match probe_port(&path) {
                        // Not a terminal after all (`/dev/null`), or no longer looked up.
                        Err(lasting) => {
                            let _ = send(&events, LinkEvent::Failed(lasting), &stop);
                            return;
                        }
                        Ok(_) => format!("cannot open {path}: {e}; retrying every {} s", RETRY_INTERVAL.as_secs_f32()),
                    },
                },
            };
            // Say it once per distinct failure, not every second.
            if retry != last_failure {
                if !send(&events, LinkEvent::Lost(retry.clone()), &stop) {
                    return;
                }
                last_failure = retry;
            }
            sleep_unless_stopped(RETRY_INTERVAL, &stop);
        }
    })
}

/// Forward bytes until the port fails (returns why) or `stop` is set / the receiver is gone
/// (returns `None`).
fn pump(port: &mut dyn SerialPort, events: &SyncSender<LinkEvent>, stop: &AtomicBool) -> Option<String> {
    let mut buf = vec![0u8; READ_CHUNK];
    while !stop.load(Ordering::Relaxed) {
        match port.read(&mut buf) {
            Ok(0) => return Some("the port closed".into()),
            Ok(n) => {
                if !send(events, LinkEvent::Data(buf[..n].to_vec()), stop) {
                    return None;
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut || e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Some(format!("the port vanished ({e})")),
        }
    }
    None
}

fn replay_file(path: &str, events: &SyncSender<LinkEvent>, stop: &AtomicBool) {
    let mut file = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) => {
            let _ = send(events, LinkEvent::Failed(lasting_io_error(path, &e)), stop);
            return;
        }
    };
    if !send(events, LinkEvent::Connected(format!("{path} (file)")), stop) {
        return;
    }
    let mut buf = vec![0u8; READ_CHUNK];
    while !stop.load(Ordering::Relaxed) {
        match file.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => {
                if !send(events, LinkEvent::Data(buf[..n].to_vec()), stop) {
                    return;
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => {
                let _ = send(events, LinkEvent::Lost(format!("{path}: {e}")), stop);
                break;
            }
        }
    }
    let _ = send(events, LinkEvent::EndOfFile, stop);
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
        let (tx, rx) = link_channel();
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
        let (tx, rx) = link_channel();
        let stop = Arc::new(AtomicBool::new(false));
        let reader = spawn_reader("/dev/ncasense-no-such-port".into(), 115_200, tx, stop.clone());
        match rx.recv_timeout(Duration::from_secs(5)) {
            Ok(LinkEvent::Lost(m)) => {
                assert!(m.contains("/dev/ncasense-no-such-port does not exist (yet); waiting for it"), "{m}")
            }
            other => panic!("{other:?}"),
        }
        stop.store(true, Ordering::Relaxed);
        reader.join().unwrap();

        let path = std::env::temp_dir().join(format!("ncasense-link-{}.bin", std::process::id()));
        std::fs::write(&path, b"hello").unwrap();
        let (tx, rx) = link_channel();
        let reader = spawn_reader(path.display().to_string(), 0, tx, Arc::new(AtomicBool::new(false)));
        reader.join().unwrap();
        let events: Vec<LinkEvent> = rx.try_iter().collect();
        assert!(events.contains(&LinkEvent::Data(b"hello".to_vec())) && events.last() == Some(&LinkEvent::EndOfFile));
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn paths_that_can_never_be_ports_end_the_reader() {
        let dir = std::env::temp_dir().join(format!("ncasense-link-dir-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let dir_path = dir.display().to_string();
        for (path, what) in [(dir_path.as_str(), "a directory"), ("/dev/null", "a device that is not a terminal")] {
            assert_eq!(probe_port(path), Err(LinkError::NotAPort { path: path.into(), what }));
            let (tx, rx) = link_channel();
            let reader = spawn_reader(path.into(), 115_200, tx, Arc::new(AtomicBool::new(false)));
            reader.join().unwrap(); // it stops by itself: no retrying for ever
            let events: Vec<LinkEvent> = rx.try_iter().collect();
            assert_eq!(events, [LinkEvent::Failed(LinkError::NotAPort { path: path.into(), what })], "{path}");
        }
        let e = LinkError::NotAPort { path: "/dev/null".into(), what: "a device that is not a terminal" };
        assert!(
            e.to_string().starts_with("/dev/null is a device that is not a terminal; a board's port is a serial port"),
            "{e}"
        );
        let _ = std::fs::remove_dir(&dir);

        assert_eq!(probe_port("/dev/ncasense-no-such-port"), Ok(PortPath::Missing));
        let pty = PtySender::open().unwrap();
        assert_eq!(probe_port(pty.path()), Ok(PortPath::Device));
        let file = std::env::temp_dir().join(format!("ncasense-link-probe-{}.bin", std::process::id()));
        std::fs::write(&file, b"x").unwrap();
        assert_eq!(probe_port(&file.display().to_string()), Ok(PortPath::File));
        let below_a_file = format!("{}/port", file.display());
        assert!(matches!(probe_port(&below_a_file), Err(LinkError::Open { .. })), "{below_a_file}");
        std::fs::remove_file(file).unwrap();
    }

    #[test]
    fn a_consumer_that_falls_behind_holds_the_reader_back() {
        // 512 chunks to replay through a queue of 64: the reader must wait for the consumer
        // rather than read the whole file into memory.
        let path = std::env::temp_dir().join(format!("ncasense-link-queue-{}.bin", std::process::id()));
        let bytes: Vec<u8> = (0..512 * READ_CHUNK).map(|i| (i % 251) as u8).collect();
        std::fs::write(&path, &bytes).unwrap();
        let (tx, rx) = link_channel();
        let reader = spawn_reader(path.display().to_string(), 0, tx, Arc::new(AtomicBool::new(false)));
        std::thread::sleep(Duration::from_millis(300));
        assert!(!reader.is_finished(), "the reader ran ahead of a consumer that read nothing");
        let mut got = Vec::new();
        for event in rx.iter() {
            match event {
                LinkEvent::Data(d) => got.extend(d),
                LinkEvent::EndOfFile => break,
                _ => {}
            }
        }
        assert_eq!(got, bytes);
        reader.join().unwrap();
        std::fs::remove_file(path).unwrap();
    }
}
