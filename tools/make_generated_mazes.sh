#!/usr/bin/env bash
# Write the 20 generated mazes of the generalization benchmark (issue 31,
# experiments/mazes-generated.toml) into experiments/mazes/generated/: widths 7 to 11, heights
# 7 to 21, 3 to 6 exits, each `maal maze generate ... --seed 1`. The files are committed; this
# script makes them again, byte for byte (the generator is a function of its flags).
#   cargo build --release && tools/make_generated_mazes.sh [path/to/maal]
set -euo pipefail
cd "$(dirname "$0")/.."
maal="${1:-target/release/maal}"
out=experiments/mazes/generated
mkdir -p "$out"
for spec in "7 7 3" "7 9 3" "9 7 4" "9 9 3" "9 9 4" "9 11 4" "11 9 5" "11 11 3" "11 11 4" "11 11 5" \
            "11 13 6" "7 13 3" "9 15 5" "11 15 4" "9 17 3" "11 17 6" "9 19 5" "11 19 4" "9 21 6" "11 21 5"; do
  read -r w h k <<<"$spec"
  "$maal" maze generate --width "$w" --height "$h" --exits "$k" --seed 1 \
    --out "$(printf '%s/w%02d-h%02d-e%d.maze' "$out" "$w" "$h" "$k")"
done
