//! `lander`: the command line. One function per subcommand (`commands`, `mc`); the grammar is in
//! `cli`.

mod cli;
mod commands;
mod faults;
mod mc;

use clap::Parser;
use cli::{Cli, Cmd};

fn main() {
    if let Err(e) = run() {
        // The reader of the output left (`lander run --json | head -1`): nothing to say, and the
        // exit status a process stopped by SIGPIPE has.
        let reader_left = e
            .chain()
            .any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe));
        if reader_left {
            std::process::exit(141);
        }
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}

fn run() -> anyhow::Result<()> {
    match Cli::parse().cmd {
        Cmd::Reference(a) => commands::reference(a),
        Cmd::Run(a) => commands::run(a),
        Cmd::Lincov(a) => commands::lincov(a),
        Cmd::Budget(a) => commands::budget(a),
        Cmd::Trade(a) => commands::trade(a),
        Cmd::Mc(a) => mc::mc(a),
        Cmd::Sil(a) => commands::sil(a),
        Cmd::Report(a) => commands::report(a),
        Cmd::Recover(a) => commands::recover(a),
        Cmd::Replay(a) => commands::replay(a),
        Cmd::Bench(a) => commands::bench(a),
        Cmd::Faults(a) => faults::faults(a),
        Cmd::Scenario(a) => commands::scenario(a),
        Cmd::Thesis(a) => commands::thesis(a),
    }
}
