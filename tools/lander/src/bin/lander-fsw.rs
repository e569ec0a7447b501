//! `lander-fsw`: The SIL flight-software host: the `fsw` partition in its own process (started by `lander sil`).
use clap::Parser;

#[derive(Parser, Debug)]
#[command(
    name = "lander-fsw",
    version,
    about = "The SIL flight-software host: the `fsw` partition in its own process (started by `lander sil`)."
)]
struct Cli {
    #[command(flatten)]
    args: sil::fsw_host::FswArgs,
}

fn main() {
    match sil::fsw_host::main(Cli::parse().args) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("[fsw] error: {e:#}");
            std::process::exit(2);
        }
    }
}
