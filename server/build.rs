//! Records the exact versions of the main dependencies (from `Cargo.lock`) and the git commit
//! of the build (`+dirty` if tracked files differed from it) for run records.

fn main() {
    let root = arena_build_info::repository_root();
    arena_build_info::emit_git_commit(&root);
    let lock_path = root.join("Cargo.lock");
    println!("cargo:rerun-if-changed={}", lock_path.display());
    let lock = std::fs::read_to_string(&lock_path).unwrap_or_default();
    for (name, var) in [
        ("zenoh", "ARENA_ZENOH_VERSION"),
        ("rapier2d", "ARENA_RAPIER_VERSION"),
    ] {
        println!("cargo:rustc-env={var}={}", locked_version(&lock, name));
    }
}

fn locked_version(lock: &str, name: &str) -> String {
    let needle = format!("name = \"{name}\"\nversion = \"");
    lock.find(&needle)
        .and_then(|at| {
            let rest = &lock[at + needle.len()..];
            rest.find('"').map(|end| rest[..end].to_string())
        })
        .unwrap_or_else(|| "unknown".to_string())
}
