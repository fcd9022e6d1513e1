//! What every command-line tool does with its own arguments: clap parses them; `--help` and
//! `--version` print and end with status 0; a bad argument is one line on stderr, naming it,
//! and status 2.

use std::ffi::OsString;
use std::process::ExitCode;

/// Parses `argv` (the program's name first) as `C`. `Err` holds the status to end with,
/// once the help or the error has been printed.
pub fn parse<C: clap::Parser>(
    argv: impl IntoIterator<Item = impl Into<OsString> + Clone>,
) -> Result<C, ExitCode> {
    C::try_parse_from(argv).map_err(|e| {
        use clap::error::ErrorKind;
        if matches!(
            e.kind(),
            ErrorKind::DisplayHelp
                | ErrorKind::DisplayVersion
                | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
        ) {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        eprintln!("{}", one_line(&e.render().to_string()));
        ExitCode::from(2)
    })
}

/// Clap's error as one line: its first line names the argument (or, ending in ':', the next
/// one does).
fn one_line(text: &str) -> String {
    let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
    let first = lines.next().unwrap_or("error: bad arguments");
    match lines.next() {
        Some(next) if first.ends_with(':') => format!("{first} {next}"),
        _ => first.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser, Debug)]
    struct Demo {
        #[arg(long)]
        rate: f64,
    }

    #[test]
    fn a_bad_value_is_one_line_naming_the_argument() {
        let e = Demo::try_parse_from(["demo", "--rate", "fast"]).unwrap_err();
        let line = one_line(&e.render().to_string());
        assert!(
            !line.contains('\n') && line.contains("--rate") && line.contains("fast"),
            "{line}"
        );
        assert!(parse::<Demo>(["demo", "--rate", "fast"]).is_err());
        assert_eq!(parse::<Demo>(["demo", "--rate", "2.5"]).unwrap().rate, 2.5);
    }
}
