#!/usr/bin/env bash
# Checks the patched third-party crate (vendor/README.md): that the build uses it, and that it
# is exactly the published crate plus its recorded patch. Run by scripts/test.sh.
#
# 1. `cargo tree` resolves zenoh-link-tls to vendor/zenoh-link-tls at the version the patch is
#    for, zenoh at that same version (the workspace pins it: `zenoh = "=1.10.2"`), and Cargo.lock
#    has no unused patch (what a `cargo update` to another zenoh would leave).
# 2. The published crate (from Cargo's cache, fetched through the registry if absent) with
#    vendor/zenoh-link-tls.patch applied equals vendor/zenoh-link-tls file for file.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
name=zenoh-link-tls
version=1.10.2
fail() { echo "check-vendor: $*" >&2; exit 1; }

if grep -q '^\[\[patch.unused\]\]' Cargo.lock; then
    fail "Cargo.lock lists an unused patch: the vendored $name $version is not in the build"
fi
resolved="$(cargo tree --locked --offline -e normal -i "$name" --prefix none 2>/dev/null | head -1 || true)"
[[ "$resolved" == "$name v$version ($root/vendor/$name)" ]] \
    || fail "$name resolves to '$resolved', not v$version from vendor/$name"
zenoh="$(cargo tree --locked --offline -e normal -i zenoh --prefix none 2>/dev/null | head -1 || true)"
[[ "$zenoh" == "zenoh v$version" ]] || fail "zenoh resolves to '$zenoh', not v$version (the patch's)"

crate="$(find "${CARGO_HOME:-$HOME/.cargo}/registry/cache" -name "$name-$version.crate" 2>/dev/null | head -1)"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
if [[ -z "$crate" ]]; then
    # The patched crate replaces the published one, so Cargo never downloaded it: fetch it.
    mkdir -p "$tmp/fetch/src"
    printf '[package]\nname = "fetch"\nversion = "0.0.0"\nedition = "2021"\n[dependencies]\n%s = "=%s"\n' \
        "$name" "$version" >"$tmp/fetch/Cargo.toml"
    : >"$tmp/fetch/src/lib.rs"
    (cd "$tmp/fetch" && cargo fetch --quiet) || fail "cannot fetch the published $name $version"
    crate="$(find "${CARGO_HOME:-$HOME/.cargo}/registry/cache" -name "$name-$version.crate" | head -1)"
fi
tar xzf "$crate" -C "$tmp"
published="$tmp/$name-$version"
patch --quiet -p1 -d "$published" <"vendor/$name.patch" || fail "vendor/$name.patch does not apply to $name $version"
for part in Cargo.toml README.md src; do
    diff -r "$published/$part" "vendor/$name/$part" >/dev/null \
        || fail "vendor/$name/$part differs from the published $version plus vendor/$name.patch"
done
echo "check-vendor: $name $version = published + vendor/$name.patch, and in the build"
