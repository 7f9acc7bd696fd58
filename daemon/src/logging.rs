//! Where a process's log goes: journald's native protocol when systemd connected stderr to
//! the journal (every `tracing` field becomes a journal field that `journalctl` can filter
//! on), otherwise text on stderr, in colour only on a terminal (journald and log files store
//! escape codes verbatim).
//!
//! systemd tells a service that its stderr is the journal by setting `JOURNAL_STREAM` to the
//! `DEVICE:INODE` of that stream (systemd.exec(5), "Environment variables in spawned
//! processes"); a program compares it with `fstat` of its stderr, so a child whose stderr was
//! redirected elsewhere keeps writing text there.

use std::io::IsTerminal;
use std::os::unix::fs::MetadataExt;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;

/// Where the log is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogOutput {
    /// journald's native protocol (`/run/systemd/journal/socket`), structured fields.
    Journal,
    /// Text on stderr with ANSI colours: stderr is a terminal.
    Terminal,
    /// Plain text on stderr: a file, a pipe, or a journal stream we were not told about.
    Plain,
}

/// Chooses the output from `$JOURNAL_STREAM` (`journal_stream`, "DEVICE:INODE" in decimal),
/// stderr's device and inode numbers (`stderr_dev_ino`, `None` when stderr cannot be
/// `fstat`ed) and whether stderr is a terminal.
pub fn choose(
    journal_stream: Option<&str>,
    stderr_dev_ino: Option<(u64, u64)>,
    stderr_is_terminal: bool,
) -> LogOutput {
    let journal = journal_stream.and_then(|v| {
        let (dev, ino) = v.split_once(':')?;
        Some((dev.parse::<u64>().ok()?, ino.parse::<u64>().ok()?))
    });
    match (journal, stderr_dev_ino) {
        (Some(j), Some(e)) if j == e => LogOutput::Journal,
        _ if stderr_is_terminal => LogOutput::Terminal,
        _ => LogOutput::Plain,
    }
}

/// stderr's (device, inode), as `JOURNAL_STREAM` states them.
fn stderr_dev_ino() -> Option<(u64, u64)> {
    let meta = std::fs::metadata("/proc/self/fd/2").ok()?;
    Some((meta.dev(), meta.ino()))
}

/// Logs at `info`, or as `RUST_LOG` says, to the output [`choose`] picks; `identifier` is the
/// journal's `SYSLOG_IDENTIFIER` (`journalctl -t flightd-link`). Falls back to plain text
/// when the journal socket cannot be opened. A second call is a no-op.
///
/// iceoryx2's own log (its "No config file was loaded, a config with default values will be
/// used" warning at every start: flightd uses the defaults on purpose) is cut to errors
/// unless `IOX2_LOG_LEVEL` says otherwise.
pub fn init(identifier: &str) {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let filter = || {
        tracing_subscriber::EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"))
    };
    let stderr = std::io::stderr();
    let output = choose(
        std::env::var("JOURNAL_STREAM").ok().as_deref(),
        stderr_dev_ino(),
        stderr.is_terminal(),
    );
    if output == LogOutput::Journal {
        match tracing_journald::layer() {
            Ok(journal) => {
                let _ = tracing_subscriber::registry()
                    .with(filter())
                    .with(journal.with_syslog_identifier(identifier.to_string()))
                    .try_init();
                return;
            }
            Err(e) => eprintln!("journald's socket cannot be opened ({e}); logging as text"),
        }
    }
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(output == LogOutput::Terminal)
        .with_env_filter(filter())
        .try_init();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_journal_only_when_stderr_is_the_stream_systemd_named() {
        assert_eq!(
            choose(Some("25:4711"), Some((25, 4711)), false),
            LogOutput::Journal
        );
        // systemd set it for the service, but this process's stderr went elsewhere (a child
        // redirected to a file): text there.
        assert_eq!(
            choose(Some("25:4711"), Some((25, 4712)), false),
            LogOutput::Plain
        );
        assert_eq!(
            choose(Some("25:4711"), Some((26, 4711)), true),
            LogOutput::Terminal
        );
        assert_eq!(
            choose(Some("garbage"), Some((25, 4711)), false),
            LogOutput::Plain
        );
        assert_eq!(choose(Some("25:4711"), None, false), LogOutput::Plain);
        assert_eq!(choose(None, Some((25, 4711)), true), LogOutput::Terminal);
        assert_eq!(choose(None, None, false), LogOutput::Plain);
    }
}
