//! Logging and progress bars on stderr. Log lines go through the progress bars' writer
//! (tracing-indicatif), so that bars and lines never overwrite each other; `-q` hides both.

use tracing::Span;
use tracing_indicatif::IndicatifLayer;
use tracing_indicatif::filter::{IndicatifFilter, hide_indicatif_span_fields};
use tracing_indicatif::span_ext::IndicatifSpanExt;
use tracing_subscriber::fmt::format::DefaultFields;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer};

/// Installs the subscriber: level from `-v`/`-q` (or `COMPLETE4D_LOG`), bars only for the spans
/// [`Bar`] makes.
pub fn init_logging(verbose: u8, quiet: bool) {
    let level = if quiet {
        "error"
    } else {
        match verbose {
            0 => "info",
            1 => "debug",
            _ => "trace",
        }
    };
    let filter = EnvFilter::try_from_env("COMPLETE4D_LOG")
        .unwrap_or_else(|_| EnvFilter::new(format!("complete4d={level},warn")));
    let bars = IndicatifLayer::new();
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(bars.get_stderr_writer())
        .with_target(false)
        .without_time()
        .fmt_fields(hide_indicatif_span_fields(DefaultFields::new()))
        .with_filter(filter);
    let _ = tracing_subscriber::registry()
        .with(fmt)
        .with(bars.with_filter(IndicatifFilter::new(false)))
        .try_init();
}

/// A progress bar (a span that tracing-indicatif draws); a no-op with `-q`.
pub struct Bar {
    span: Option<Span>,
}

impl Bar {
    /// A bar counting `what`, of unknown length until [`Bar::set`].
    pub fn new(what: &str, quiet: bool) -> Self {
        if quiet {
            return Self { span: None };
        }
        let span = tracing::info_span!("progress", "indicatif.pb_show" = true);
        if let Ok(style) = indicatif::ProgressStyle::with_template(&format!(
            "{{bar:40}} {{pos}}/{{len}} {what} {{elapsed}} (eta {{eta}}) {{msg}}"
        )) {
            span.pb_set_style(&style);
        }
        span.pb_start();
        Self { span: Some(span) }
    }

    /// Position, length and message.
    pub fn set(&self, pos: u64, len: u64, msg: &str) {
        if let Some(s) = &self.span {
            s.pb_set_length(len);
            s.pb_set_position(pos);
            s.pb_set_message(msg);
        }
    }
}
