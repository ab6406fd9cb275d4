//! The `vtinv` command line: a thin layer over the library. Every error is printed as
//! `error: ...` on stderr with exit code 2 (clap's usage errors also exit with 2); `invert
//! --dir` and `eval --dir` exit with 1 when they skipped some inputs and did the others; a
//! reader that closes standard output early ends the command quietly with 141.

// Numerical code: `!(a > b)` is the NaN-rejecting comparison, on purpose, and index loops over
// parallel arrays read closer to the formulas than iterator chains.
#![allow(
    clippy::neg_cmp_op_on_partial_ord,
    clippy::nonminimal_bool,
    clippy::needless_range_loop
)]

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cli;

#[derive(Parser)]
#[command(
    name = "vtinv",
    version,
    about = "Physiological articulatory inversion of speech (Dang & Honda model)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate the articulatory model under constant muscle activations.
    Simulate(cli::simulate::SimulateArgs),
    /// Drive the model through a timed articulatory target sequence (TOML).
    Articulate(cli::articulate::ArticulateArgs),
    /// Formants and bandwidths of an area function given as CSV (length_cm,area_cm2).
    Tube(cli::tube::TubeArgs),
    /// Build, merge, inspect and plot codebooks of muscle-activation patterns.
    Codebook(cli::codebook::CodebookArgs),
    /// Formant and F0 tracks of a WAV recording.
    Formants(cli::formants::FormantsArgs),
    /// Estimate muscle activations, vocal-tract shapes and targets from a WAV recording.
    Invert(cli::invert::InvertArgs),
    /// Score an inversion against X-ray microbeam pellet data (one task or a speaker folder).
    Eval(cli::eval::EvalArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(args) => cli::simulate::run(args),
        Command::Tube(args) => cli::tube::run(args),
        Command::Articulate(args) => cli::articulate::run(args),
        Command::Codebook(args) => cli::codebook::run(args),
        Command::Formants(args) => cli::formants::run(args),
        Command::Invert(args) => match cli::invert::run(args) {
            // Some files of a --dir were skipped, the others written: exit 1.
            Ok(cli::invert::Completion::Partial) => return ExitCode::from(1),
            other => other.map(|_| ()),
        },
        Command::Eval(args) => match cli::eval::run(args) {
            // Some tasks of a --dir were skipped, the others scored: exit 1.
            Ok(cli::invert::Completion::Partial) => return ExitCode::from(1),
            other => other.map(|_| ()),
        },
    };
    match result {
        Ok(()) if cli::stdout_was_closed() => ExitCode::from(STDOUT_CLOSED_EXIT),
        Ok(()) => ExitCode::SUCCESS,
        Err(error) if cli::is_closed_stdout(&error) => ExitCode::from(STDOUT_CLOSED_EXIT),
        Err(error) => {
            eprintln!("error: {}", printable(&error.to_string()));
            ExitCode::from(2)
        }
    }
}

/// Exit code when the reader of standard output went away (`vtinv codebook info F | head`):
/// the shell's code for a process ended by SIGPIPE (128 + 13), as the Unix tools end. The
/// command has finished its output files; nothing is printed.
const STDOUT_CLOSED_EXIT: u8 = 141;

/// A message with control characters (other than line breaks and tabs) escaped: error
/// messages quote pieces of the input (a TOML excerpt, a file name), which may be binary.
fn printable(message: &str) -> String {
    message
        .chars()
        .map(|c| {
            if c.is_control() && c != '\n' && c != '\t' {
                c.escape_unicode().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}
