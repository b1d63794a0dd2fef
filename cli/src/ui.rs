//! stderr progress (indicatif, hidden when stderr is not a terminal or with --quiet) and messages.

use std::io::Write;
use std::path::Path;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

pub struct Ui {
    quiet: bool,
    bar: Option<ProgressBar>,
}

impl Ui {
    /// A bar is shown for batches (more than one input) unless `quiet`.
    pub fn new(quiet: bool, total: usize) -> Ui {
        let bar = (!quiet && total > 1).then(|| {
            let b = ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr());
            b.set_style(
                ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b
        });
        Ui { quiet, bar }
    }

    fn print_err(&self, line: &str) {
        match &self.bar {
            Some(b) if !b.is_hidden() => b.suspend(|| eprintln!("{line}")),
            _ => eprintln!("{line}"),
        }
    }

    pub fn start(&self, input: &Path) {
        if let Some(b) = &self.bar {
            b.set_message(input.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default());
        }
    }

    pub fn done(&self) {
        if let Some(b) = &self.bar {
            b.inc(1);
        }
    }

    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }

    /// A result line for people (stdout; not used with --json).
    pub fn info(&self, line: &str) {
        if !self.quiet {
            match &self.bar {
                Some(b) if !b.is_hidden() => b.suspend(|| self.stdout(line)),
                _ => self.stdout(line),
            }
        }
    }

    /// A note for people on stderr (when stdout carries a report).
    #[cfg_attr(not(feature = "eval"), allow(dead_code))]
    pub fn note(&self, line: &str) {
        if !self.quiet {
            self.print_err(line);
        }
    }

    pub fn warn(&self, line: &str) {
        if !self.quiet {
            self.print_err(&format!("warning: {line}"));
        }
    }

    /// Errors are printed even with --quiet.
    pub fn error(&self, line: &str) {
        self.print_err(&format!("error: {line}"));
    }

    /// One line on stdout (JSON).
    pub fn stdout(&self, line: &str) {
        out(line);
    }
}

/// One line on stdout; a closed stdout (a pipe whose reader quit) ends the process with status 0.
pub fn out(line: &str) {
    let stdout = std::io::stdout();
    let mut l = stdout.lock();
    if let Err(e) = writeln!(l, "{line}").and_then(|_| l.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: cannot write to stdout: {e}");
        std::process::exit(crate::exit::Code::Output as i32);
    }
}
