//! # ncasense-tui: the terminal view of a live session
//!
//! A consumer of the device crate's [`LiveSession`], like the JSON lines of `ncasense live` and
//! the swarm's `--sensor port`: it draws what the session reads, and sends the user's keys back
//! as session commands. The terminal view of `ncasense live` (ratatui over crossterm): the board's readings
//! (`--rows` x `--cols`, 4x4 by default) as a heatmap (values written in the cells when they
//! fit), every agent's estimate and their mean drawn on the board, and the link's health.
//! Keys: `q`/Esc/Ctrl-C quit, `z` takes a new baseline (empty the board first), `r` restarts
//! the agents.
//!
//! Both panels show the board frame of SPEC §1 with y pointing up, so row 0 (y < 0) is the
//! bottom row of the heatmap.

#![forbid(unsafe_code)]
#![deny(missing_docs)]

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use ncasense_board::BoardGeometry;
use ncasense_device::session::{FrameUpdate, LiveSession, Phase, SessionError, Update};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Style};
use ratatui::symbols::Marker;
use ratatui::text::Line;
use ratatui::widgets::canvas::{Canvas, Points, Rectangle};
use ratatui::widgets::{Block, Borders, Paragraph};
use ratatui::Frame;

/// Coil pitch of the drawing, mm (the paper's board).
const PITCH: f64 = BoardGeometry::PAPER.pitch;
/// Coil side of the drawing, mm (the paper's board).
const COIL: f64 = BoardGeometry::PAPER.coil_size;

/// Why the view stopped before the user quit.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// Standard output is not a terminal.
    #[error("the live view needs a terminal; use --json to print one line per frame")]
    NotATerminal,
    /// The terminal could not be read or drawn.
    #[error("terminal: {0}")]
    Terminal(#[from] std::io::Error),
    /// The session failed (link, agents or recording).
    #[error(transparent)]
    Session(#[from] SessionError),
}

/// What the view returns.
pub type Result<T> = std::result::Result<T, ViewError>;

/// What the header says about the session.
pub struct Labels {
    /// The model in use.
    pub model: String,
    /// How readings are made.
    pub readings: String,
}

/// What the view shows besides the session: the labels and the link's latest status line.
struct ViewState<'a> {
    labels: &'a Labels,
    status: String,
}

/// Run the interactive view on `session` (reading `port`) until the user quits, or after
/// `frames` frames.
pub fn run_view(session: &mut LiveSession, labels: &Labels, port: &str, frames: Option<u64>) -> Result<()> {
    if !std::io::stdout().is_terminal() {
        return Err(ViewError::NotATerminal);
    }
    let mut view = ViewState { labels, status: format!("opening {port}") };
    let mut terminal = ratatui::init();
    let result = (|| -> Result<()> {
        let mut last: Option<FrameUpdate> = None;
        let mut seen = 0u64;
        let mut last_draw = Instant::now() - Duration::from_secs(1);
        loop {
            while event::poll(Duration::ZERO)? {
                if let Event::Key(k) = event::read()? {
                    if k.kind != KeyEventKind::Press {
                        continue;
                    }
                    match k.code {
                        KeyCode::Char('q') | KeyCode::Esc => return Ok(()),
                        KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => return Ok(()),
                        KeyCode::Char('z') => session.rebaseline()?,
                        KeyCode::Char('r') => session.restart_agents()?,
                        _ => {}
                    }
                }
            }
            match session.next_update(Duration::from_millis(30))? {
                None => {}
                Some(Update::Frame(report)) => {
                    seen += 1;
                    last = Some(*report);
                    if frames.is_some_and(|n| seen >= n) {
                        return Ok(());
                    }
                }
                Some(Update::Connected(p)) => view.status = format!("connected to {p}"),
                Some(Update::Lost(why)) => view.status = why,
                Some(Update::Ended) => view.status = "end of file (press q)".into(),
            }
            if last_draw.elapsed() >= Duration::from_millis(50) {
                terminal.draw(|f| draw(f, session, &view, last.as_ref()))?;
                last_draw = Instant::now();
            }
        }
    })();
    ratatui::restore();
    result
}

fn draw(f: &mut Frame, session: &LiveSession, view: &ViewState, report: Option<&FrameUpdate>) {
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Length(1), Constraint::Min(10), Constraint::Length(1)])
        .split(f.area());
    f.render_widget(
        Paragraph::new(format!("ncasense live | model: {} | readings: {}", view.labels.model, view.labels.readings)),
        rows[0],
    );
    f.render_widget(Paragraph::new("q quit | z new baseline (empty the board) | r restart agents"), rows[2]);
    let cols = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Length(42), Constraint::Min(30), Constraint::Length(34)])
        .split(rows[1]);
    let board = session.board();
    draw_heatmap(f, cols[0], board, report);
    draw_board(f, cols[1], board, report);
    draw_stats(f, cols[2], session, view, report);
}

fn heat(v: f32, max: f32) -> Color {
    let t = if max > 0.0 { (v / max).clamp(0.0, 1.0) } else { 0.0 };
    // Dark blue -> red -> yellow.
    let r = (255.0 * (2.0 * t).min(1.0)) as u8;
    let g = (255.0 * (2.0 * t - 1.0).max(0.0)) as u8;
    let b = (120.0 * (1.0 - t)) as u8;
    Color::Rgb(r, g, b)
}

fn draw_heatmap(f: &mut Frame, area: Rect, (rows, cols): (usize, usize), report: Option<&FrameUpdate>) {
    let block = Block::default().borders(Borders::ALL).title("readings (row 0 at bottom)");
    let inner = block.inner(area);
    f.render_widget(block, area);
    let Some(report) = report else {
        f.render_widget(Paragraph::new("waiting for frames..."), inner);
        return;
    };
    let values: Vec<f32> = match &report.readings {
        Some(r) => r.clone(),
        None => vec![0.0; report.codes.len()],
    };
    let max = values.iter().cloned().fold(0.0f32, f32::max);
    let grid_rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints(vec![Constraint::Ratio(1, rows as u32); rows])
        .split(inner);
    for (screen_row, area_row) in grid_rows.iter().enumerate() {
        let row = rows - 1 - screen_row;
        let cells = Layout::default()
            .direction(Direction::Horizontal)
            .constraints(vec![Constraint::Ratio(1, cols as u32); cols])
            .split(*area_row);
        for (col, cell) in cells.iter().enumerate() {
            let k = row * cols + col;
            let v = values.get(k).copied().unwrap_or(0.0);
            let flagged = report.flags.get(k).copied().unwrap_or(0) != 0;
            let text = if cell.width < 4 {
                // Too narrow for a number (a big board in a small terminal): colour only.
                String::new()
            } else if report.readings.is_none() {
                "base".to_string()
            } else if flagged {
                format!("F{:x}", report.flags[k])
            } else {
                format!("{v:.1}")
            };
            let style = Style::default().bg(heat(v, max)).fg(if flagged { Color::Magenta } else { Color::White });
            f.render_widget(Paragraph::new(text).style(style).centered(), *cell);
        }
    }
}

fn draw_board(f: &mut Frame, area: Rect, (rows, cols): (usize, usize), report: Option<&FrameUpdate>) {
    let title = match report {
        Some(r) => format!("estimates: mean ({:.1}, {:.1}) mm", r.mean[0], r.mean[1]),
        None => "estimates".into(),
    };
    let agents: Vec<(f64, f64)> =
        report.map(|r| r.estimates.iter().map(|e| (e[0] as f64, e[1] as f64)).collect()).unwrap_or_default();
    let mean = report.map(|r| (r.mean[0] as f64, r.mean[1] as f64));
    // The board frame of SPEC §1: origin at the centre, half-width cols * pitch / 2.
    let (half_w, half_h) = (cols as f64 * PITCH / 2.0, rows as f64 * PITCH / 2.0);
    let canvas = Canvas::default()
        .block(Block::default().borders(Borders::ALL).title(title))
        .marker(Marker::Braille)
        .x_bounds([-half_w - 5.0, half_w + 5.0])
        .y_bounds([-half_h - 5.0, half_h + 5.0])
        .paint(move |ctx| {
            for row in 0..rows {
                for col in 0..cols {
                    let cx = -half_w + (col as f64 + 0.5) * PITCH;
                    let cy = -half_h + (row as f64 + 0.5) * PITCH;
                    ctx.draw(&Rectangle {
                        x: cx - COIL / 2.0,
                        y: cy - COIL / 2.0,
                        width: COIL,
                        height: COIL,
                        color: Color::DarkGray,
                    });
                }
            }
            ctx.draw(&Points { coords: &agents, color: Color::Cyan });
            if let Some((x, y)) = mean {
                let cross: Vec<(f64, f64)> =
                    (-6..=6).flat_map(|d| [(x + d as f64 * 0.8, y), (x, y + d as f64 * 0.8)]).collect();
                ctx.draw(&Points { coords: &cross, color: Color::Yellow });
            }
        });
    f.render_widget(canvas, area);
}

fn draw_stats(f: &mut Frame, area: Rect, session: &LiveSession, view: &ViewState, report: Option<&FrameUpdate>) {
    let stats = session.stats();
    let s = stats.stream;
    let mut lines = vec![
        Line::from(view.status.clone()),
        Line::from(""),
        Line::from(format!("frame rate   {:6.1} Hz", report.map(|r| r.fps).unwrap_or(0.0))),
        Line::from(format!("frames       {:8}", s.frames)),
        Line::from(format!("dropped      {:8}", s.dropped)),
        Line::from(format!("CRC errors   {:8}", s.crc_errors)),
        Line::from(format!("malformed    {:8}", s.malformed)),
        Line::from(format!("wrong size   {:8}", s.wrong_size)),
        Line::from(format!("resyncs      {:8}", s.resyncs)),
        Line::from(format!("restarts     {:8}", s.sequence_restarts)),
        Line::from(format!("flagged rdg  {:8}", s.flagged)),
        Line::from(format!("NCA steps    {:8}", stats.agent_steps)),
    ];
    if let Some(rec) = &stats.recording {
        lines.push(Line::from(format!("recording    {:8} -> {}", rec.frames, rec.dir.display())));
        if let Some(samples) = rec.dataset_samples {
            lines.push(Line::from(format!("data set     {samples:8} samples")));
        }
    }
    if let Some(r) = report {
        lines.push(Line::from(""));
        lines.push(Line::from(format!("seq {} at {:.2} s", r.seq, r.timestamp_us as f64 / 1e6)));
        if r.phase == Phase::Baseline {
            lines.push(Line::from("taking baseline: keep the board empty"));
        }
    }
    if let Some(e) = session.last_bad_block() {
        lines.push(Line::from(""));
        lines.push(Line::from(format!("last bad block: {e}")));
    }
    let p = Paragraph::new(lines)
        .block(Block::default().borders(Borders::ALL).title("link"))
        .wrap(ratatui::widgets::Wrap { trim: true });
    f.render_widget(p, area);
}

#[cfg(test)]
mod tests {
    use super::*;
    use ldc1614::ChannelReading;
    use ncasense_device::link::LinkEvent;
    use ncasense_device::protocol::{encode_frame, Frame as WireFrame};
    use ncasense_device::session::{SessionConfig, StreamConfig};
    use ncasense_model::{NcaConfig, NcaModel};
    use rand::SeedableRng;
    use ratatui::backend::TestBackend;
    use ratatui::Terminal;

    /// A session over in-memory frames of a `rows x cols` board, coil `pressed` lowered by `by`
    /// codes from the second frame on, and every frame it yields.
    fn session(rows: usize, cols: usize, seqs: &[u32], pressed: usize, by: u32) -> (LiveSession, Vec<FrameUpdate>) {
        let (tx, rx) = std::sync::mpsc::channel();
        for &seq in seqs {
            let channels = (0..rows * cols)
                .map(|k| ChannelReading::from_word(if seq > 0 && k == pressed { 25_000_000 - by } else { 25_000_000 }))
                .collect();
            let mut bytes = Vec::new();
            encode_frame(&WireFrame { sequence: seq, timestamp_us: seq * 50_000, channels }, &mut bytes).unwrap();
            tx.send(LinkEvent::Data(bytes)).unwrap();
        }
        drop(tx);
        let mut stream = StreamConfig::new("in memory", rows, cols);
        stream.baseline_frames = 1;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let model = NcaModel::new(NcaConfig::paper_absolute(), &mut rng);
        let config = SessionConfig { steps_per_frame: 1, ..SessionConfig::new(stream, model) };
        let mut session = LiveSession::from_events(rx, config).unwrap();
        let mut reports = Vec::new();
        while let Some(update) = session.next_update(Duration::from_millis(100)).unwrap() {
            match update {
                Update::Frame(f) => reports.push(*f),
                Update::Ended => break,
                _ => {}
            }
        }
        (session, reports)
    }

    fn screen(session: &LiveSession, report: Option<&FrameUpdate>, w: u16, h: u16) -> String {
        let labels = Labels { model: "untrained".into(), readings: "uncalibrated".into() };
        let view = ViewState { labels: &labels, status: "connected to test".into() };
        let mut terminal = Terminal::new(TestBackend::new(w, h)).unwrap();
        terminal.draw(|f| draw(f, session, &view, report)).unwrap();
        terminal.backend().buffer().content().iter().map(|c| c.symbol()).collect()
    }

    #[test]
    fn the_view_shows_readings_estimates_and_link_health() {
        let (session, reports) = session(4, 4, &[0, 1, 3], 6, 25_600);
        assert_eq!(reports.len(), 3);
        assert_eq!(reports[2].readings.as_ref().unwrap()[6], 100.0);
        let text = screen(&session, reports.last(), 120, 30);
        assert!(text.contains("100.0"), "coil 6 reading in the heatmap");
        assert!(text.contains("dropped             1"), "one frame missing by sequence");
        assert!(text.contains("estimates: mean ("));
        assert!(text.contains("seq 3 at 0.15 s"));
        assert!(text.contains("model: untrained | readings: uncalibrated"));
    }

    #[test]
    fn an_8x8_board_is_drawn() {
        let (session, reports) = session(8, 8, &[0, 1], 45, 12_800);
        assert_eq!(reports.len(), 2);
        let text = screen(&session, reports.last(), 160, 40);
        assert!(text.contains("50.0"), "coil (5, 5) reading in the heatmap");
    }
}
