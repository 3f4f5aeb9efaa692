//! The live screen of `supervisor top`: redrawn about twice a second from
//! the latest snapshot; `q`, Esc or Ctrl-C quit and restore the terminal.

use std::time::{Duration, Instant};

use ratatui::crossterm::event::{self, Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Paragraph, Row, Table};
use ratatui::{DefaultTerminal, Frame};

use super::feed::Feeds;
use super::snapshot::snapshot;
use super::table::{rows, PipelineRows, HEADER};

/// Time between redraws.
const REFRESH: Duration = Duration::from_millis(500);
/// Time between looks for pipelines that started or ended.
const DISCOVER_EVERY: Duration = Duration::from_secs(1);
/// Lines of one pipeline's box: borders, heading, four processes, the plant.
const PIPELINE_HEIGHT: u16 = 8;

/// Whether a key press ends top.
pub fn quits(key: &KeyEvent) -> bool {
    key.kind == KeyEventKind::Press
        && match key.code {
            KeyCode::Char('q') | KeyCode::Char('Q') | KeyCode::Esc => true,
            KeyCode::Char('c') => key.modifiers.contains(KeyModifiers::CONTROL),
            _ => false,
        }
}

/// Run the live screen until a quit key, SIGTERM or SIGINT.
pub fn run(feeds: &mut Feeds) -> anyhow::Result<()> {
    let mut terminal = ratatui::try_init()?;
    let result = live(&mut terminal, feeds);
    let restored = ratatui::try_restore();
    result?;
    Ok(restored?)
}

fn live(terminal: &mut DefaultTerminal, feeds: &mut Feeds) -> anyhow::Result<()> {
    let mut next_discovery = Instant::now();
    let mut problem = None;
    loop {
        if Instant::now() >= next_discovery {
            problem = feeds.discover().err().map(|e| e.to_string());
            next_discovery = Instant::now() + DISCOVER_EVERY;
        }
        feeds.poll();
        let shown = rows(&snapshot(
            &feeds.observed(),
            nbeam_shared::clock::monotonic_ns(),
        ));
        terminal.draw(|f| draw(f, &shown, problem.as_deref()))?;
        let until = Instant::now() + REFRESH;
        while let Some(left) = until.checked_duration_since(Instant::now()) {
            if feeds.interrupted() {
                return Ok(());
            }
            if event::poll(left.min(Duration::from_millis(100)))? {
                if let Event::Key(key) = event::read()? {
                    if quits(&key) {
                        return Ok(());
                    }
                }
            }
        }
    }
}

fn draw(frame: &mut Frame, pipelines: &[PipelineRows], problem: Option<&str>) {
    let area = frame.area();
    let [head, body] = Layout::vertical([Constraint::Length(1), Constraint::Min(0)]).areas(area);
    let status = match problem {
        Some(p) => format!("nbeam top: {p}"),
        None => format!(
            "nbeam top: {} pipeline(s); q, Esc or Ctrl-C quits",
            pipelines.len()
        ),
    };
    frame.render_widget(Paragraph::new(status), head);
    if pipelines.is_empty() {
        frame.render_widget(
            Paragraph::new("no pipeline found (no service <prefix>/health/<role>)"),
            body,
        );
        return;
    }
    let boxes = Layout::vertical(
        pipelines
            .iter()
            .map(|_| Constraint::Length(PIPELINE_HEIGHT)),
    )
    .split(body);
    for (p, area) in pipelines.iter().zip(boxes.iter()) {
        draw_pipeline(frame, p, *area);
    }
}

fn draw_pipeline(frame: &mut Frame, p: &PipelineRows, area: Rect) {
    let block = Block::default()
        .borders(Borders::ALL)
        .title(Line::from(p.title.as_str()));
    let inner = block.inner(area);
    frame.render_widget(block, area);
    let [table_area, plant_area] =
        Layout::vertical([Constraint::Length(5), Constraint::Length(1)]).areas(inner);
    let widths = [
        Constraint::Length(11),
        Constraint::Length(8),
        Constraint::Length(6),
        Constraint::Length(10),
        Constraint::Length(13),
        Constraint::Length(13),
        Constraint::Length(8),
    ];
    let header = Row::new(HEADER).style(Style::default().add_modifier(Modifier::BOLD));
    let body = p
        .rows
        .iter()
        .map(|r| Row::new(r.iter().map(String::as_str)));
    frame.render_widget(Table::new(body, widths).header(header), table_area);
    frame.render_widget(Paragraph::new(p.plant.as_str()), plant_area);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn q_escape_and_ctrl_c_quit_and_other_keys_do_not() {
        let key = |code, modifiers| KeyEvent::new(code, modifiers);
        let none = KeyModifiers::NONE;
        assert!(quits(&key(KeyCode::Char('q'), none)));
        assert!(quits(&key(KeyCode::Esc, none)));
        assert!(quits(&key(KeyCode::Char('c'), KeyModifiers::CONTROL)));
        assert!(!quits(&key(KeyCode::Char('c'), none)));
        assert!(!quits(&key(KeyCode::Char('x'), none)));
        let mut release = key(KeyCode::Char('q'), none);
        release.kind = KeyEventKind::Release;
        assert!(!quits(&release));
    }
}
