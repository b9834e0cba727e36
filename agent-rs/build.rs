//! The git commit of the build (`ARENA_GIT_COMMIT`, for `agent.json`).

fn main() {
    arena_build_info::emit_git_commit(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
}
