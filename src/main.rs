use clap::Parser;
use medxr::cli::Cli;
use std::process::ExitCode;

fn main() -> ExitCode {
    // `medxr info ... | head` should end quietly, as command-line tools do, not panic on EPIPE.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // A crash is still one line on stderr, not a backtrace.
    std::panic::set_hook(Box::new(|info| {
        // A codec's panic on malformed data is caught and reported as that file's error.
        if medxr_volume::dicom::inside_codec() {
            return;
        }
        let message = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        let place = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        eprintln!("medxr: internal error{place}: {message}");
    }));
    let cli = Cli::parse();
    match medxr::commands::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("medxr: {message}");
            ExitCode::FAILURE
        }
    }
}
