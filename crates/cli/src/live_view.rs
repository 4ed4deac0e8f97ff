//! The terminal view of `ncasense live` (ratatui over crossterm): the 4x4 readings as a
//! heatmap, every agent's estimate and their mean drawn on the board, and the link's health.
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
const HALF: f64 = 75.0;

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
    draw_heatmap(f, cols[0], report);
    draw_board(f, cols[1], report);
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

fn draw_heatmap(f: &mut Frame, area: Rect, report: Option<&FrameReport>) {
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
    let grid_rows =
        Layout::default().direction(Direction::Vertical).constraints([Constraint::Ratio(1, 4); 4]).split(inner);
    for (screen_row, area_row) in grid_rows.iter().enumerate() {
        let row = 3 - screen_row;
        let cells = Layout::default()
            .direction(Direction::Horizontal)
            .constraints([Constraint::Ratio(1, 4); 4])
            .split(*area_row);
        for (col, cell) in cells.iter().enumerate() {
            let k = row * 4 + col;
            let v = values.get(k).copied().unwrap_or(0.0);
            let flagged = report.flags.get(k).copied().unwrap_or(0) != 0;
            let text = if report.readings.is_none() {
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

fn draw_board(f: &mut Frame, area: Rect, report: Option<&FrameReport>) {
    let title = match report {
        Some(r) => format!("estimates: mean ({:.1}, {:.1}) mm", r.mean[0], r.mean[1]),
        None => "estimates".into(),
    };
    let agents: Vec<(f64, f64)> =
        report.map(|r| r.estimates.iter().map(|e| (e[0] as f64, e[1] as f64)).collect()).unwrap_or_default();
    let mean = report.map(|r| (r.mean[0] as f64, r.mean[1] as f64));
    let canvas = Canvas::default()
        .block(Block::default().borders(Borders::ALL).title(title))
        .marker(Marker::Braille)
        .x_bounds([-HALF - 5.0, HALF + 5.0])
        .y_bounds([-HALF - 5.0, HALF + 5.0])
        .paint(move |ctx| {
            for row in 0..4 {
                for col in 0..4 {
                    let cx = -HALF + (col as f64 + 0.5) * PITCH;
                    let cy = -HALF + (row as f64 + 0.5) * PITCH;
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
}
