//! `arena-fuzz`: runs a campaign on every decoder the network reaches (see the library's docs).
//!
//! ```text
//! arena-fuzz [--inputs N] [--seed S] [--target NAME]... [--crashes DIR]
//! ```
//! `--inputs` per target (default 1 000 000), `--seed` of the campaign (default 1), `--target`
//! to run only some (default all), `--crashes` where failing inputs are written (default
//! `fuzz-crashes`). Prints one line per target; exits 1 if any target failed.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use arena_fuzz::{cov, fuzz, CountingAlloc, TARGETS};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

fn main() -> Result<()> {
    let mut inputs = 1_000_000u64;
    let mut seed = 1u64;
    let mut only: Vec<String> = Vec::new();
    let mut crashes = PathBuf::from("fuzz-crashes");
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = || args.next().with_context(|| format!("{arg} needs a value"));
        match arg.as_str() {
            "--inputs" => inputs = value()?.parse().context("--inputs: a number")?,
            "--seed" => seed = value()?.parse().context("--seed: a number")?,
            "--target" => only.push(value()?),
            "--crashes" => crashes = PathBuf::from(value()?),
            "-h" | "--help" => {
                println!("arena-fuzz [--inputs N] [--seed S] [--target NAME]... [--crashes DIR]");
                println!(
                    "targets: {}",
                    TARGETS.iter().map(|t| t.name).collect::<Vec<_>>().join(" ")
                );
                return Ok(());
            }
            other => bail!("unknown argument {other} (--help)"),
        }
    }
    for name in &only {
        if !TARGETS.iter().any(|t| t.name == name) {
            bail!("no target {name} (--help lists them)");
        }
    }
    let guided = cov::counters() > 0;
    println!(
        "arena-fuzz: {inputs} inputs per target, seed {seed}, {}",
        if guided {
            format!("coverage-guided ({} edge counters)", cov::counters())
        } else {
            "not instrumented: unguided (scripts/fuzz.sh builds the guided fuzzer)".to_string()
        }
    );
    println!(
        "{:<18} {:>9} {:>9} {:>9} {:>6} {:>8} {:>8} {:>9} {:>10} {:>7}",
        "target",
        "inputs",
        "accepted",
        "refused",
        "panics",
        "alloc>",
        "corpus",
        "features",
        "peak_alloc",
        "secs"
    );
    let mut failed = false;
    for target in TARGETS
        .iter()
        .filter(|t| only.is_empty() || only.iter().any(|n| n == t.name))
    {
        let report = fuzz(target, inputs, seed);
        println!(
            "{:<18} {:>9} {:>9} {:>9} {:>6} {:>8} {:>8} {:>9} {:>10} {:>7.1}",
            report.target,
            report.inputs,
            report.accepted,
            report.refused,
            report.panics.len(),
            report.over_alloc.len(),
            report.corpus,
            report.features,
            report.peak_alloc_bytes,
            report.secs
        );
        if !report.passed() {
            failed = true;
            std::fs::create_dir_all(&crashes)?;
            for (i, (input, message)) in report.panics.iter().enumerate() {
                let path = crashes.join(format!("{}-panic-{i}.bin", report.target));
                std::fs::write(&path, input)?;
                println!("  panic: {message} (input: {})", path.display());
            }
            for (i, (input, bytes)) in report.over_alloc.iter().enumerate() {
                let path = crashes.join(format!("{}-alloc-{i}.bin", report.target));
                std::fs::write(&path, input)?;
                println!(
                    "  allocated {bytes} bytes for {} (input: {})",
                    input.len(),
                    path.display()
                );
            }
        }
    }
    if failed {
        bail!("some targets failed: inputs in {}", crashes.display());
    }
    Ok(())
}
