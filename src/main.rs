//! `tpdg` command line: a thin front end over the library. It parses the arguments and
//! dispatches; each command lives in its own file under `src/cli/`.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    cli::Cli::parse().run()
}
