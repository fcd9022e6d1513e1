#!/usr/bin/env bash
# Builds the patched DDS stack that pe_hybrid compiles against, from the published crates:
#   1. takes each crate of third_party/patches/crates.txt at the version Cargo.lock names
#      (fetching it through cargo when the local registry cache lacks it);
#   2. checks the .crate file's SHA-256 against the registry checksum recorded there (and,
#      when fetched, against the registry index's own through a scratch lock file);
#   3. unpacks it into third_party/crates/<name>-<version> (git-ignored) and applies
#      third_party/patches/<name>/*.patch in order;
#   4. writes .cargo/config.toml (git-ignored), whose [patch.crates-io] points cargo there.
# It does nothing when the crates, the patches and the config are already as they would be.
# Run by launch_scripts/setup_debian.sh; on its own: launch_scripts/patch_crates.sh [--force]
set -euo pipefail
cd "$(dirname "$0")/.."
list=third_party/patches/crates.txt
out=third_party/crates
cargo_home=${CARGO_HOME:-$HOME/.cargo}

die() { echo "error: patch_crates: $*" >&2; exit 1; }
command -v patch >/dev/null || die "the 'patch' program is missing (Debian package 'patch')"
command -v sha256sum >/dev/null || die "sha256sum is missing (Debian package 'coreutils')"

# The crate list: name version sha256, comments and blank lines skipped.
mapfile -t crates < <(sed -e 's/#.*//' -e '/^[[:space:]]*$/d' "$list")
((${#crates[@]})) || die "$list names no crate"

[ -f Cargo.lock ] || die "no Cargo.lock: it names the versions the patches are for"
locked_version() { # the version Cargo.lock has for crate $1
  awk -v n="$1" '$1 == "name" && $3 == "\"" n "\"" { getline; gsub(/"/, "", $3); print $3; exit }' Cargo.lock
}
# Every crate at the version the patches are for, before anything is touched.
for line in "${crates[@]}"; do
  read -r name version _ <<<"$line"
  locked=$(locked_version "$name")
  [ -n "$locked" ] || die "Cargo.lock has no package '$name'"
  [ "$locked" = "$version" ] || die "Cargo.lock has $name $locked, but the patches in third_party/patches/$name are for $version (update $list and the patches together)"
done
# A .cargo/config.toml of the user's own is not ours to replace.
marker="# Written by launch_scripts/patch_crates.sh"
if [ -f .cargo/config.toml ] && ! grep -qF "$marker" .cargo/config.toml; then
  die ".cargo/config.toml exists and was not written by this script: move it aside (or merge its settings into ~/.cargo/config.toml) and run again"
fi

# What the result depends on: the list, every patch, and the locked versions. Unchanged
# stamp, nothing to do.
shopt -s nullglob
stamp=$(cat "$list" third_party/patches/*/*.patch <(for l in "${crates[@]}"; do read -r n _ <<<"$l"; locked_version "$n"; done) | sha256sum | cut -d' ' -f1)
if [ "${1:-}" != "--force" ] && [ -f "$out/.stamp" ] && [ "$(cat "$out/.stamp")" = "$stamp" ] \
  && [ -f .cargo/config.toml ]; then
  touch "$out/COLCON_IGNORE"
  exit 0
fi

find_crate_file() { # $1 name, $2 version, $3 sha256: the cached .crate with that checksum
  local f
  for f in "$cargo_home"/registry/cache/*/"$1-$2.crate"; do
    [ -f "$f" ] && [ "$(sha256sum "$f" | cut -d' ' -f1)" = "$3" ] && { echo "$f"; return 0; }
  done
  return 1
}

fetch_crate() { # $1 name, $2 version, $3 expected sha: fetch through cargo, check the index's checksum
  local scratch
  scratch=$(mktemp -d)
  mkdir -p "$scratch/src"
  : >"$scratch/src/lib.rs"
  cat >"$scratch/Cargo.toml" <<EOF
[package]
name = "pe-hybrid-fetch-scratch"
version = "0.0.0"
edition = "2021"
[lib]
path = "src/lib.rs"
[dependencies]
$1 = { version = "=$2", default-features = false }
EOF
  echo "== fetching $1 $2 from the registry" >&2
  (cd "$scratch" && cargo fetch -q) || { rm -rf "$scratch"; die "cargo could not fetch $1 $2"; }
  local index_sum
  index_sum=$(awk -v n="$1" -v v="$2" '$1 == "name" && $3 == "\"" n "\"" { getline; if ($3 == "\"" v "\"") { getline; getline; gsub(/"/, "", $3); print $3; exit } }' "$scratch/Cargo.lock")
  rm -rf "$scratch"
  [ "$index_sum" = "$3" ] || die "the registry index gives $1 $2 the checksum '$index_sum', $list records $3"
}

# Built aside, then swapped in: a failure leaves the previous tree and config as they were.
new="$out.new"
rm -rf "$new"
mkdir -p "$new"
config="$marker: the published crates with pe_hybrid's fixes
# (third_party/patches). It takes precedence over Cargo.toml's [patch.crates-io].
[patch.crates-io]"
for line in "${crates[@]}"; do
  read -r name version sum <<<"$line"
  file=$(find_crate_file "$name" "$version" "$sum") || {
    fetch_crate "$name" "$version" "$sum"
    file=$(find_crate_file "$name" "$version" "$sum") \
      || die "no $name-$version.crate with SHA-256 $sum in $cargo_home/registry/cache after fetching: refusing any other"
  }
  # -m: the files get the time of unpacking, so cargo rebuilds whatever a patch change touched
  tar -xzmf "$file" -C "$new"
  dir="$new/$name-$version"
  [ -f "$dir/Cargo.toml" ] || die "$file did not unpack to $dir"
  n=0
  for p in third_party/patches/"$name"/*.patch; do
    [ -f "$p" ] || continue
    patch -d "$dir" -p1 --forward --batch --quiet --fuzz=0 --no-backup-if-mismatch <"$p" || die "$p does not apply to $name $version"
    n=$((n + 1))
  done
  echo "== $name $version: checksum ok, $n patch(es) applied in $out/$name-$version" >&2
  config+=$'\n'"$name = { path = \"$out/$name-$version\" }"
done
echo "$stamp" >"$new/.stamp"
# colcon must not take the crates' own test packages (rustdds ships a CMake one) for
# packages of a workspace that holds this checkout.
touch "$new/COLCON_IGNORE"
rm -rf "$out"
mv "$new" "$out"
mkdir -p .cargo
printf '%s\n' "$config" >.cargo/config.toml
