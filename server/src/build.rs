//! What built this binary, for the records (`config.toml`'s `[versions]`, `study.json`): the
//! one place that reads the build script's variables.

/// Arena's version.
pub const ARENA_VERSION: &str = env!("CARGO_PKG_VERSION");
/// The git commit of the build (`+dirty` if tracked files differed from it).
pub const GIT_COMMIT: &str = env!("ARENA_GIT_COMMIT");
/// The exact zenoh version in `Cargo.lock`.
pub const ZENOH_VERSION: &str = env!("ARENA_ZENOH_VERSION");
/// The exact rapier2d version in `Cargo.lock`.
pub const RAPIER_VERSION: &str = env!("ARENA_RAPIER_VERSION");

/// `(name, version)` of Arena, its commit, zenoh and rapier2d, in that order.
pub const VERSIONS: [(&str, &str); 4] = [
    ("arena", ARENA_VERSION),
    ("commit", GIT_COMMIT),
    ("zenoh", ZENOH_VERSION),
    ("rapier2d", RAPIER_VERSION),
];
