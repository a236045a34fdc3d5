//! The `pointao` command line: parse, dispatch to [`cli`], print one line on failure.

mod cli;

use clap::Parser;

fn main() {
    let cli = cli::Cli::parse();
    if let Err(e) = cli::run(cli) {
        eprintln!("pointao: {}", cli::one_line(&e));
        std::process::exit(1);
    }
}
