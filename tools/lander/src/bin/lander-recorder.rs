//! `lander-recorder`: The SIL recorder: every frame of a run into an MCAP file (started by `lander sil --record`).
use clap::Parser;

#[derive(Parser, Debug)]
#[command(
    name = "lander-recorder",
    version,
    about = "The SIL recorder: every frame of a run into an MCAP file (started by `lander sil --record`)."
)]
struct Cli {
    #[command(flatten)]
    args: sil::recorder::RecorderArgs,
}

fn main() {
    match sil::recorder::main(Cli::parse().args) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("[recorder] error: {e:#}");
            std::process::exit(2);
        }
    }
}
