//! The `pointao` command line: parse, dispatch to [`cli`], print one line on failure.

mod cli;

use clap::Parser;

fn main() {
    let cli = match cli::Cli::try_parse() {
        Ok(cli) => cli,
        // --help and --version print as clap lays them out; a bad flag gets one line, like every other error.
        Err(e) if e.use_stderr() => {
            eprintln!("pointao: {} (see --help)", cli::clap_one_line(&e));
            std::process::exit(2);
        }
        Err(e) => e.exit(),
    };
    if let Err(e) = pointao::staging::clean_up_on_signals() {
        eprintln!(
            "pointao: warning: cannot set up signal handling ({e}); an interrupted run may leave a staging folder"
        );
    }
    if let Err(e) = cli::run(cli) {
        eprintln!("pointao: {}", cli::one_line(&e));
        std::process::exit(1);
    }
}
