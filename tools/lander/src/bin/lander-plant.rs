//! `lander-plant`: The SIL plant process: the dispersed plant, driving the lockstep (started by `lander sil`).
use clap::Parser;

#[derive(Parser, Debug)]
#[command(
    name = "lander-plant",
    version,
    about = "The SIL plant process: the dispersed plant, driving the lockstep (started by `lander sil`)."
)]
struct Cli {
    #[command(flatten)]
    args: sil::plant_host::PlantArgs,
}

fn main() {
    match sil::plant_host::main(Cli::parse().args) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("[plant] error: {e:#}");
            std::process::exit(2);
        }
    }
}
