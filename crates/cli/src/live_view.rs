//! The terminal view of `ncasense live` (ratatui over crossterm): the board's readings
//! (`--rows` x `--cols`, 4x4 by default) as a heatmap (values written in the cells when they
//! fit), every agent's estimate and their mean drawn on the board, and the link's health.
//! Keys: `q`/Esc/Ctrl-C quit, `z` takes a new baseline (empty the board first), `r` restarts
//! the agents.
//!
//! Both panels show the board frame of SPEC §1 with y pointing up, so row 0 (y < 0) is the
//! bottom row of the heatmap.

use std::io::IsTerminal;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Style};
use ratatui::symbols::Marker;
use ratatui::text::Line;
use ratatui::widgets::canvas::{Canvas, Points, Rectangle};
use ratatui::widgets::{Block, Borders, Paragraph};
use ratatui::Frame;

use ncasense::device::link::LinkEvent;

use crate::live::{next_input, start_link, FrameReport, Input, LiveArgs, LiveSession};

const PITCH: f64 = 37.5;
const COIL: f64 = 30.0;

/// Run the interactive view until the user quits (or `--frames` / a replayed file ends).
pub fn run_view(args: &LiveArgs, session: &mut LiveSession) -> Result<()> {
    if !std::io::stdout().is_terminal() {
        bail!("the live view needs a terminal; use --json to print one line per frame");
    }
    let (rx, stop) = start_link(args);
    let mut terminal = ratatui::init();
    let result = (|| -> Result<()> {
        let mut last: Option<FrameReport> = None;
        let mut frames = 0u64;
        let mut last_draw = Instant::now() - Duration::from_secs(1);
        let mut ended = false;
        loop {
            while event::poll(Duration::ZERO)? {
                if let Event::Key(k) = event::read()? {
                    if k.kind != KeyEventKind::Press {
                        continue;
                    }
                    match k.code {
                        KeyCode::Char('q') | KeyCode::Esc => return Ok(()),
                        KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => return Ok(()),
                        KeyCode::Char('z') => session.rezero(),
                        KeyCode::Char('r') => session.reset_agents(),
                        _ => {}
                    }
                }
            }
            if !ended {
                match next_input(&rx, Duration::from_millis(30)) {
                    None => ended = true,
                    Some(Input::Tick) => {}
                    Some(Input::Link(LinkEvent::Data(bytes))) => {
                        for report in session.on_bytes(&bytes)? {
                            frames += 1;
                            last = Some(report);
                        }
                        if args.frames.is_some_and(|n| frames >= n) {
                            return Ok(());
                        }
                    }
                    Some(Input::Link(LinkEvent::Connected(p))) => {
                        session.status = format!("connected to {p}");
                        session.decoder.reset_stream();
                    }
                    Some(Input::Link(LinkEvent::Lost(why))) => session.status = why,
                    Some(Input::Link(LinkEvent::EndOfFile)) => {
                        session.status = "end of file (press q)".into();
                        ended = true;
                    }
                }
            } else {
                std::thread::sleep(Duration::from_millis(30));
            }
            if last_draw.elapsed() >= Duration::from_millis(50) {
                terminal.draw(|f| draw(f, session, last.as_ref()))?;
                last_draw = Instant::now();
            }
        }
    })();
    stop.store(true, Ordering::Relaxed);
    ratatui::restore();
    result
}

fn draw(f: &mut Frame, session: &LiveSession, report: Option<&FrameReport>) {
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Length(1), Constraint::Min(10), Constraint::Length(1)])
        .split(f.area());
    f.render_widget(
        Paragraph::new(format!("ncasense live | model: {} | readings: {}", session.model_name, session.scale_name)),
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
    draw_stats(f, cols[2], session, report);
}

fn heat(v: f32, max: f32) -> Color {
    let t = if max > 0.0 { (v / max).clamp(0.0, 1.0) } else { 0.0 };
    // Dark blue -> red -> yellow.
    let r = (255.0 * (2.0 * t).min(1.0)) as u8;
    let g = (255.0 * (2.0 * t - 1.0).max(0.0)) as u8;
    let b = (120.0 * (1.0 - t)) as u8;
    Color::Rgb(r, g, b)
}

fn draw_heatmap(f: &mut Frame, area: Rect, (rows, cols): (usize, usize), report: Option<&FrameReport>) {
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

fn draw_board(f: &mut Frame, area: Rect, (rows, cols): (usize, usize), report: Option<&FrameReport>) {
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

fn draw_stats(f: &mut Frame, area: Rect, session: &LiveSession, report: Option<&FrameReport>) {
    let s = session.decoder.stats();
    let mut lines = vec![
        Line::from(session.status.clone()),
        Line::from(""),
        Line::from(format!("frame rate   {:6.1} Hz", report.map(|r| r.fps).unwrap_or(0.0))),
        Line::from(format!("frames       {:8}", s.frames)),
        Line::from(format!("dropped      {:8}", s.frames_missed)),
        Line::from(format!("CRC errors   {:8}", s.crc_errors)),
        Line::from(format!("malformed    {:8}", s.malformed)),
        Line::from(format!("resyncs      {:8}", s.resyncs)),
        Line::from(format!("restarts     {:8}", s.sequence_restarts)),
        Line::from(format!("flagged rdg  {:8}", session.pipeline.flagged())),
        Line::from(format!("NCA steps    {:8}", session.swarm.steps_done())),
    ];
    if let Some((dir, n, samples)) = session.recording() {
        lines.push(Line::from(format!("recording    {n:8} -> {dir}")));
        if let Some(s) = samples {
            lines.push(Line::from(format!("data set     {s:8} samples")));
        }
    }
    if let Some(r) = report {
        lines.push(Line::from(""));
        lines.push(Line::from(format!("seq {} at {:.2} s", r.seq, r.timestamp_us as f64 / 1e6)));
        if r.phase == "baseline" {
            lines.push(Line::from("taking baseline: keep the board empty"));
        }
    }
    if let Some(e) = session.decoder.last_error() {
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
    use crate::device::WireArg;
    use ldc1614::ChannelReading;
    use ncasense::device::protocol::{encode_frame, Frame as WireFrame};
    use ratatui::backend::TestBackend;
    use ratatui::Terminal;

    fn args() -> LiveArgs {
        LiveArgs {
            port: "/dev/null".into(),
            baud: 115_200,
            rows: 4,
            cols: 4,
            model: None,
            calibration: None,
            codes_per_unit: 256.0,
            threshold: None,
            steps_per_frame: 1,
            baseline_frames: 1,
            wire: WireArg::Auto,
            json: false,
            record: None,
            label: None,
            settle_frames: 0,
            frames: None,
            seed: 1,
        }
    }

    #[test]
    fn the_view_shows_readings_estimates_and_link_health() {
        let mut session = LiveSession::new(&args()).unwrap();
        let mut bytes = Vec::new();
        for seq in [0u32, 1, 3] {
            let channels = (0..16)
                .map(|k| ChannelReading::from_word(if seq > 0 && k == 6 { 25_000_000 - 25_600 } else { 25_000_000 }))
                .collect();
            encode_frame(&WireFrame { sequence: seq, timestamp_us: seq * 50_000, channels }, &mut bytes).unwrap();
        }
        let reports = session.on_bytes(&bytes).unwrap();
        assert_eq!(reports.len(), 3);
        assert_eq!(reports[2].readings.as_ref().unwrap()[6], 100.0);
        let mut terminal = Terminal::new(TestBackend::new(120, 30)).unwrap();
        terminal.draw(|f| draw(f, &session, reports.last())).unwrap();
        let text: String = terminal.backend().buffer().content().iter().map(|c| c.symbol()).collect();
        assert!(text.contains("100.0"), "coil 6 reading in the heatmap");
        assert!(text.contains("dropped             1"), "one frame missing by sequence");
        assert!(text.contains("estimates: mean ("));
        assert!(text.contains("seq 3 at 0.15 s"));
    }

    #[test]
    fn an_8x8_board_is_read_and_drawn_and_other_sizes_are_refused() {
        let mut session = LiveSession::new(&LiveArgs { rows: 8, cols: 8, ..args() }).unwrap();
        assert_eq!(session.board(), (8, 8));
        let frame = |seq: u32, n: usize| {
            let channels = (0..n)
                .map(|k| ChannelReading::from_word(if seq > 0 && k == 45 { 25_000_000 - 12_800 } else { 25_000_000 }))
                .collect();
            let mut bytes = Vec::new();
            encode_frame(&WireFrame { sequence: seq, timestamp_us: seq * 50_000, channels }, &mut bytes).unwrap();
            bytes
        };
        let mut bytes = frame(0, 64);
        bytes.extend(frame(1, 64));
        let reports = session.on_bytes(&bytes).unwrap();
        assert_eq!(reports.len(), 2);
        let r = &reports[1];
        assert_eq!(r.readings.as_ref().unwrap().len(), 64);
        assert_eq!(r.readings.as_ref().unwrap()[45], 50.0, "coil (5, 5) of the 8x8 board");
        assert_eq!(r.estimates.len(), 64);
        // The untrained agents start at their cells: the 8x8 board's corners are at +-131.25 mm.
        assert_eq!(reports[0].estimates[0], [-131.25, -131.25]);
        let mut terminal = Terminal::new(TestBackend::new(160, 40)).unwrap();
        terminal.draw(|f| draw(f, &session, reports.last())).unwrap();
        let text: String = terminal.backend().buffer().content().iter().map(|c| c.symbol()).collect();
        assert!(text.contains("50.0"), "coil (5, 5) reading in the heatmap");

        // A 4x4 sender to an 8x8 session: skipped, and after a few frames a clear error.
        let mut wrong = Vec::new();
        for seq in 2..2 + crate::live::WRONG_SIZE_FRAMES as u32 {
            wrong.extend(frame(seq, 16));
        }
        let e = session.on_bytes(&wrong).unwrap_err().to_string();
        assert!(e.contains("frames of 16 channels") && e.contains("--rows 8 --cols 8 expects 64"), "{e}");
        // One odd frame between good ones is only counted.
        let mut session = LiveSession::new(&LiveArgs { rows: 8, cols: 8, ..args() }).unwrap();
        let mut mixed = frame(0, 64);
        mixed.extend(frame(1, 16));
        mixed.extend(frame(2, 64));
        assert_eq!(session.on_bytes(&mixed).unwrap().len(), 2);
        assert_eq!(session.decoder.stats().malformed, 1);

        for (rows, cols) in [(0, 4), (16, 16)] {
            let e = LiveSession::new(&LiveArgs { rows, cols, ..args() }).err().unwrap().to_string();
            assert!(e.contains("rows * cols <= 255"), "{e}");
        }
    }
}
