//! `cargo xtask completions` and `cargo xtask man`: shell completions (bash, zsh, fish) and
//! man pages of the three binaries, from their clap definitions (`msas_*::cli`), into
//! `target/completions/` and `target/man/`.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use clap::CommandFactory as _;
use clap_complete::Shell;

use crate::root;

/// The binaries' command definitions.
fn commands() -> Vec<clap::Command> {
    vec![
        msas_record::cli::Cli::command(),
        msas_sim::cli::Cli::command(),
        msas_analyze::cli::Cli::command(),
    ]
}

/// Writes the completions of every binary for bash, zsh and fish; returns the files.
pub fn completions(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    for shell in [Shell::Bash, Shell::Zsh, Shell::Fish] {
        let out = dir.join(shell.to_string());
        std::fs::create_dir_all(&out)
            .with_context(|| format!("cannot create {}", out.display()))?;
        for mut command in commands() {
            let name = command.get_name().to_owned();
            let path = clap_complete::generate_to(shell, &mut command, &name, &out)
                .with_context(|| format!("cannot write the {shell} completions of {name}"))?;
            written.push(path);
        }
    }
    Ok(written)
}

/// Writes a man page for every binary and every subcommand (`msas-analyze-localize.1`, …);
/// returns the files.
pub fn man(dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut written = Vec::new();
    for command in commands() {
        let mut pages = vec![command.clone()];
        let name = command.get_name().to_owned();
        pages.extend(
            command
                .get_subcommands()
                .filter(|s| s.get_name() != "help")
                .map(|s| s.clone().name(format!("{name}-{}", s.get_name()))),
        );
        for page in pages {
            let path = dir.join(format!("{}.1", page.get_name()));
            let mut bytes = Vec::new();
            clap_mangen::Man::new(page)
                .render(&mut bytes)
                .with_context(|| format!("cannot render the man page {}", path.display()))?;
            std::fs::write(&path, bytes)
                .with_context(|| format!("cannot write {}", path.display()))?;
            written.push(path);
        }
    }
    Ok(written)
}

/// `cargo xtask completions`.
pub fn run_completions() -> Result<()> {
    for path in completions(&root().join("target/completions"))? {
        println!("{}", path.display());
    }
    Ok(())
}

/// `cargo xtask man`.
pub fn run_man() -> Result<()> {
    for path in man(&root().join("target/man"))? {
        println!("{}", path.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn man_pages_and_completions_name_the_options_users_type() {
        let dir = tempfile::tempdir().unwrap();
        let pages = man(dir.path()).unwrap();
        let page = |name: &str| {
            let path = pages.iter().find(|p| p.ends_with(name)).unwrap();
            std::fs::read_to_string(path).unwrap()
        };
        // roff escapes hyphens: \\- in the page.
        assert!(page("msas-record.1").contains("duration\\-s"));
        assert!(page("msas-analyze-localize.1").contains("reference\\-run"));
        assert!(page("msas-sim-drive.1").contains("length\\-m"));
        let files = completions(dir.path()).unwrap();
        assert_eq!(files.len(), 9);
        let bash = std::fs::read_to_string(dir.path().join("bash/msas-analyze.bash")).unwrap();
        assert!(bash.contains("--exclude-disturbed") && bash.contains("neighbor-train"));
    }
}
