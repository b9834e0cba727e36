//! For build scripts (`arena`, `arena-agent`, the Python agent's native module): the git commit
//! a binary is built from, which its records name (`config.toml`, `paper.json`, `agent.json`).
//!
//! [`emit_git_commit`] sets `ARENA_GIT_COMMIT` for the crate being built (`env!` reads it): the
//! short commit, `+dirty` when tracked files differed from it, `unknown` outside a git checkout.
//! It tells cargo to run the build script again when `HEAD`, the branch it points to, the packed
//! refs or the index change — found through `git rev-parse --git-path`, so a linked worktree
//! (whose `.git` is a file) is watched as well as a plain checkout.

#![warn(missing_docs)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn git(root: &Path, args: &[&str]) -> Option<String> {
    // `--no-optional-locks`: `git status` must not rewrite the index it is watched by (it
    // refreshes the index's stat data when it may): with the write, every build ran this build
    // script again and recompiled its crate (a minute for `arena-server`).
    let out = Command::new("git")
        .arg("--no-optional-locks")
        .arg("-C")
        .arg(root)
        .args(args)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// The commit of the checkout at `root` (`abcdef012345`, `abcdef012345+dirty` or `unknown`).
pub fn git_commit(root: &Path) -> String {
    match git(root, &["rev-parse", "--short=12", "HEAD"]) {
        Some(commit) => {
            let dirty = git(root, &["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            format!("{commit}{}", if dirty { "+dirty" } else { "" })
        }
        None => "unknown".to_string(),
    }
}

/// The git files whose change may change [`git_commit`] (those that exist).
pub fn watched_files(root: &Path) -> Vec<PathBuf> {
    let mut names = vec!["HEAD".to_string(), "index".into(), "packed-refs".into()];
    if let Some(branch) = git(root, &["symbolic-ref", "-q", "HEAD"]) {
        names.push(branch);
    }
    names
        .iter()
        .filter_map(|name| {
            git(
                root,
                &["rev-parse", "--path-format=absolute", "--git-path", name],
            )
        })
        .map(PathBuf::from)
        .filter(|path| path.is_file())
        .collect()
}

/// The repository's root for a build script of a crate one directory below it: the parent of
/// `CARGO_MANIFEST_DIR`, read when the build script *runs*. (`concat!(env!(…))` would bake in the
/// path the build script was compiled at: a target directory copied from another worktree then
/// watched and read that worktree's files.)
pub fn repository_root() -> PathBuf {
    let manifest = std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_else(|| ".".into());
    PathBuf::from(manifest).join("..")
}

/// Prints, for cargo, `ARENA_GIT_COMMIT` = [`git_commit`] of the checkout at `root` and a
/// `rerun-if-changed` line per [`watched_files`]. Call it from a build script with the
/// repository's root ([`repository_root`]).
pub fn emit_git_commit(root: impl AsRef<Path>) {
    let root = root.as_ref();
    for file in watched_files(root) {
        println!("cargo:rerun-if-changed={}", file.display());
    }
    println!("cargo:rustc-env=ARENA_GIT_COMMIT={}", git_commit(root));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn this_checkout_has_a_commit_and_watched_files() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let commit = git_commit(&root);
        if commit == "unknown" {
            return; // built from a source archive, not a checkout
        }
        let hex = commit.trim_end_matches("+dirty");
        assert!(
            hex.len() == 12 && hex.bytes().all(|b| b.is_ascii_hexdigit()),
            "{commit}"
        );
        let watched = watched_files(&root);
        assert!(watched.iter().any(|p| p.ends_with("HEAD")), "{watched:?}");
        assert!(watched.iter().all(|p| p.is_absolute()), "{watched:?}");
    }

    #[test]
    fn outside_a_checkout_the_commit_is_unknown() {
        let dir = std::env::temp_dir();
        if git(&dir, &["rev-parse", "HEAD"]).is_none() {
            assert_eq!(git_commit(&dir), "unknown");
            assert!(watched_files(&dir).is_empty());
        }
    }
}
