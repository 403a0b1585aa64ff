//! Progress bars on stderr for long command-line work (files of a large load, cases of a cohort,
//! images of a DRR series): drawn only when stderr is a terminal, so logs and pipes stay clean.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A bar of `total` steps counted in `unit`s, hidden where stderr is not a terminal.
pub fn bar(total: u64, what: &str, unit: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
    let template = format!("{what} [{{bar:30}}] {{pos}}/{{len}} {unit} ({{eta}} left)");
    bar.set_style(
        ProgressStyle::with_template(&template)
            .expect("the template's keys are indicatif's")
            .progress_chars("#>-"),
    );
    bar
}
