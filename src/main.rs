use clap::Parser;
use medxr::cli::{Cli, Command};
use medxr::headless::{RenderOptions, render_frame};
use std::process::ExitCode;

fn main() -> ExitCode {
    // A crash is still one line on stderr, not a backtrace.
    std::panic::set_hook(Box::new(|info| {
        let message = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        let place = info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
        eprintln!("medxr: internal error{place}: {message}");
    }));
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("medxr: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        Some(Command::Info(args)) => {
            let volume = medxr::open_volume(args.path.as_deref(), args.frame)?;
            let probes = args.probe.iter().map(|p| medxr::info::parse_probe(p)).collect::<Result<Vec<_>, _>>()?;
            if args.json {
                println!("{}", medxr::info::to_json(&volume, &probes)?);
            } else {
                print!("{}", medxr::info::to_text(&volume, &probes)?);
            }
            Ok(())
        }
        Some(Command::Render(args)) => {
            let volume = medxr::open_volume(args.path.as_deref(), args.frame)?;
            let options = RenderOptions {
                width: args.width,
                height: args.height,
                view: args.view,
                projection: args.projection,
                log: true,
            };
            let frame = render_frame(volume, &options)?;
            frame.write_png(&args.out)?;
            println!("wrote {} ({}x{})", args.out.display(), frame.width, frame.height);
            Ok(())
        }
        None => {
            let volume = medxr::open_volume(cli.path.as_deref(), cli.frame)?;
            medxr::gpu::probe_adapter()?;
            match medxr::desktop::desktop_app(volume, cli.view, cli.projection).run() {
                bevy::app::AppExit::Success => Ok(()),
                bevy::app::AppExit::Error(code) => Err(format!("the viewer stopped with error code {code}")),
            }
        }
    }
}
