#!/usr/bin/env bash
# Start a multi-process MAAL run: the env-server plus one process per agent, over iceoryx2.
# Builds the workspace if needed; takes the flags of `maal train` plus --followers, --wait and
# --run-id (see README.md). With no arguments: ql-maal on the default maze, decentralized P^i.
set -euo pipefail
here="$(cd "$(dirname "$(readlink -f "${BASH_SOURCE[0]}")")" && pwd)"
cargo build --release --quiet --workspace --manifest-path "$here/Cargo.toml"
exec "$here/target/release/maal" launch "$@"
