//! The README's command lines against the command line's own definition (issue 14): every
//! subcommand clap knows has a line in the README's usage block, and every flag a line
//! mentions exists on that subcommand (or globally). Data-driven over clap's subcommands,
//! so a new subcommand fails here until the README shows it; a README line of a
//! subcommand this build lacks (one merged from another branch later) is not checked.

use bendfield::cli::Cli;
use clap::CommandFactory;
use std::collections::BTreeMap;

/// The usage block: the indented lines of "## Commands" from the first `bendfield` line to
/// the first blank line, continuation lines joined to their command.
fn usage_lines() -> Vec<String> {
    let readme = include_str!("../README.md");
    let section = readme
        .split("\n## Commands\n")
        .nth(1)
        .expect("README has a ## Commands section");
    let mut lines: Vec<String> = Vec::new();
    let mut started = false;
    for line in section.lines() {
        let trimmed = line.trim();
        if !started {
            if line.starts_with("    bendfield") {
                started = true;
            } else {
                continue;
            }
        }
        if trimmed.is_empty() {
            break;
        }
        assert!(
            line.starts_with("    "),
            "usage block line not indented: {line}"
        );
        if trimmed.starts_with("bendfield") {
            lines.push(trimmed.to_string());
        } else {
            let last = lines.last_mut().expect("a continuation follows a command");
            last.push(' ');
            last.push_str(trimmed);
        }
    }
    assert!(lines.len() > 3, "usage block not found: {lines:?}");
    lines
}

/// `--long` and `-s` flags of a usage line.
fn flags(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    for word in line.split(|c: char| c.is_whitespace() || "[]|".contains(c)) {
        let word = word.trim_end_matches(['.', ',']);
        let name = word.split('=').next().unwrap_or(word);
        let is_long = name.len() > 2
            && name.starts_with("--")
            && name[2..]
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-');
        let is_short = name.len() == 2
            && name.starts_with('-')
            && name.chars().nth(1).is_some_and(|c| c.is_ascii_lowercase());
        if is_long || is_short {
            out.push(name.to_string());
        }
    }
    out
}

/// Whether `flag` is an argument of `cmd`.
fn has_flag(cmd: &clap::Command, flag: &str) -> bool {
    cmd.get_arguments().any(|a| match flag.strip_prefix("--") {
        Some(long) => a.get_long() == Some(long),
        None => a.get_short() == flag.chars().nth(1),
    })
}

/// The README's lines by subcommand ("" for the global line).
fn by_subcommand() -> BTreeMap<String, Vec<String>> {
    let mut map: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for line in usage_lines() {
        let second = line.split_whitespace().nth(1).unwrap_or("");
        let key = if second.starts_with(['[', '-']) {
            String::new()
        } else {
            second.to_string()
        };
        map.entry(key).or_default().push(line);
    }
    map
}

#[test]
fn every_subcommand_has_a_readme_line() {
    let lines = by_subcommand();
    let cli = Cli::command();
    for sub in cli.get_subcommands() {
        let name = sub.get_name();
        assert!(
            lines.contains_key(name),
            "README's usage block has no `bendfield {name}` line"
        );
    }
    assert!(lines.contains_key(""), "README shows no global-flags line");
}

#[test]
fn every_readme_flag_exists_in_clap() {
    let cli = Cli::command();
    let globals: Vec<&clap::Arg> = cli.get_arguments().filter(|a| a.is_global_set()).collect();
    let is_global = |f: &str| {
        globals.iter().any(|a| match f.strip_prefix("--") {
            Some(long) => a.get_long() == Some(long),
            None => a.get_short() == f.chars().nth(1),
        })
    };
    for (sub, lines) in by_subcommand() {
        for line in &lines {
            for flag in flags(line) {
                if sub.is_empty() {
                    assert!(
                        is_global(&flag),
                        "README global flag {flag} is not global in clap"
                    );
                    continue;
                }
                // A subcommand of another branch, not in this build: nothing to check yet.
                let Some(cmd) = cli.find_subcommand(&sub) else {
                    continue;
                };
                assert!(
                    has_flag(cmd, &flag) || is_global(&flag),
                    "README: `bendfield {sub}` mentions {flag}, which `bendfield {sub} --help` lacks"
                );
            }
        }
    }
}

/// The flags the issue asks the README to show, and every global flag of clap.
#[test]
fn readme_shows_the_main_flags() {
    let lines = by_subcommand();
    let run = lines["run"].join(" ");
    for f in [
        "--layers",
        "--energy",
        "--texture",
        "--stop-after",
        "--hints",
        "--theta",
        "--set",
        "--preset",
        "--out",
    ] {
        assert!(
            flags(&run).iter().any(|g| g == f),
            "README run line lacks {f}"
        );
    }
    assert!(
        run.contains("bend3d"),
        "README run line lacks --stop-after bend3d"
    );
    let global = lines[""].join(" ");
    let cli = Cli::command();
    for a in cli.get_arguments().filter(|a| a.is_global_set()) {
        if let Some(long) = a.get_long() {
            assert!(
                flags(&global).contains(&format!("--{long}")),
                "README global line lacks --{long}"
            );
        }
        if let Some(short) = a.get_short() {
            assert!(
                flags(&global).contains(&format!("-{short}")),
                "README global line lacks -{short}"
            );
        }
    }
}

#[test]
fn readme_documents_the_exit_codes() {
    let readme = include_str!("../README.md");
    for needle in ["**0**", "**1** bad input or a failed stage", "**2** usage"] {
        assert!(readme.contains(needle), "README lacks {needle:?}");
    }
    assert!(!readme.contains(
        "Every failure is a one-line `error:` naming the file and the problem, exit code 1, and"
    ));
}
