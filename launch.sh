#!/usr/bin/env bash
# Start a multi-process MAAL run: the env-server plus one process per agent, over iceoryx2.
# Builds the workspace if needed (cargo shows its progress; the first build takes 3-10
# minutes on 2 cores); takes the flags of `maal train` plus --followers, --wait and --run-id (see
# docs/processes.md). With no arguments: ql-maal on the default maze, decentralized P^i.
set -euo pipefail
here="$(cd "$(dirname "$(readlink -f "${BASH_SOURCE[0]}")")" && pwd)"
if [ ! -x "$here/target/release/maal" ]; then
  echo "launch.sh: building maal (the first build takes 3-10 minutes on 2 cores; cargo shows its progress) ..." >&2
fi
cargo build --release --workspace --manifest-path "$here/Cargo.toml"
# the run's closing lines show how to start it again
export MAAL_LAUNCHER="$0"
exec "$here/target/release/maal" launch "$@"
