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

# What the result depends on: the list and every patch. Unchanged stamp, nothing to do.
shopt -s nullglob
stamp=$(cat "$list" third_party/patches/*/*.patch | sha256sum | cut -d' ' -f1)
if [ "${1:-}" != "--force" ] && [ -f "$out/.stamp" ] && [ "$(cat "$out/.stamp")" = "$stamp" ] \
  && [ -f .cargo/config.toml ]; then
  exit 0
fi

locked_version() { # the version Cargo.lock has for crate $1
  awk -v n="$1" '$1 == "name" && $3 == "\"" n "\"" { getline; gsub(/"/, "", $3); print $3; exit }' Cargo.lock
}

find_crate_file() { # $1 name, $2 version: the cached .crate, if any
  local f
  for f in "$cargo_home"/registry/cache/*/"$1-$2.crate"; do
    [ -f "$f" ] && { echo "$f"; return 0; }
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
  (cd "$scratch" && cargo fetch -q) || die "cargo could not fetch $1 $2"
  local index_sum
  index_sum=$(awk -v n="$1" -v v="$2" '$1 == "name" && $3 == "\"" n "\"" { getline; if ($3 == "\"" v "\"") { getline; getline; gsub(/"/, "", $3); print $3; exit } }' "$scratch/Cargo.lock")
  rm -rf "$scratch"
  [ "$index_sum" = "$3" ] || die "the registry index gives $1 $2 the checksum '$index_sum', $list records $3"
}

rm -rf "$out"
mkdir -p "$out"
config="# Written by launch_scripts/patch_crates.sh: the published crates with pe_hybrid's fixes
# (third_party/patches). It takes precedence over Cargo.toml's [patch.crates-io].
[patch.crates-io]"
for line in "${crates[@]}"; do
  read -r name version sum <<<"$line"
  locked=$(locked_version "$name")
  [ -n "$locked" ] || die "Cargo.lock has no package '$name'"
  [ "$locked" = "$version" ] || die "Cargo.lock has $name $locked, but the patches in third_party/patches/$name are for $version (update $list and the patches together)"
  file=$(find_crate_file "$name" "$version") || { fetch_crate "$name" "$version" "$sum"; file=$(find_crate_file "$name" "$version") || die "no $name-$version.crate in $cargo_home/registry/cache after fetching"; }
  got=$(sha256sum "$file" | cut -d' ' -f1)
  [ "$got" = "$sum" ] || die "$file has SHA-256 $got, the registry checksum of $name $version is $sum: refusing it"
  # -m: the files get the time of unpacking, so cargo rebuilds whatever a patch change touched
  tar -xzmf "$file" -C "$out"
  dir="$out/$name-$version"
  [ -f "$dir/Cargo.toml" ] || die "$file did not unpack to $dir"
  n=0
  for p in third_party/patches/"$name"/*.patch; do
    [ -f "$p" ] || continue
    patch -d "$dir" -p1 --forward --batch --quiet --fuzz=0 --no-backup-if-mismatch <"$p" || die "$p does not apply to $name $version"
    n=$((n + 1))
  done
  echo "== $name $version: checksum ok, $n patch(es) applied in $dir" >&2
  config+=$'\n'"$name = { path = \"$dir\" }"
done
mkdir -p .cargo
printf '%s\n' "$config" >.cargo/config.toml
echo "$stamp" >"$out/.stamp"
