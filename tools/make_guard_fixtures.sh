#!/usr/bin/env bash
# Writes tests/fixtures/guard/<name>.csv (metrics.csv of `maal train <flags>`, and <name>.eval.csv
# from eval.csv where the run writes one) for every line of
# tests/fixtures/guard/MANIFEST, with the current build. Run from the repository root. Only a
# commit that changes learning on purpose regenerates these; say so in its message.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q
dir=tests/fixtures/guard
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
grep -v '^#' "$dir/MANIFEST" | while read -r name flags; do
  [ -z "$name" ] && continue
  # shellcheck disable=SC2086
  target/release/maal train --quiet --force --out "$tmp/$name" $flags >/dev/null
  cp "$tmp/$name/metrics.csv" "$dir/$name.csv"
  if [ -f "$tmp/$name/eval.csv" ]; then cp "$tmp/$name/eval.csv" "$dir/$name.eval.csv"; fi
  echo "$name"
done
echo "made by commit $(git rev-parse --short HEAD)$(git diff --quiet || echo ' (with uncommitted changes)')" > "$dir/SOURCE"
