#!/usr/bin/env bash
# Build the Python binding (python/, PyO3 + maturin) into a virtual environment and test it:
# PettingZoo's parallel_api_test on every domain, a trajectory beside PettingZoo's
# simple_spread_v3, the episodes of a `maal train` run, and bad input; then the TensorBoard
# event files a run writes, read back with the tensorboard package. .ci/run runs this.
#   tools/test_python.sh [VENV]        (default .venv; needs target/release/maal built)
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${1:-.venv}"
if [ ! -x "$venv/bin/python" ]; then
  echo "creating the virtual environment $venv"
  python3 -m venv "$venv"
fi
echo "installing the test requirements and building the binding (the first build takes a few minutes)"
"$venv/bin/pip" install --quiet --disable-pip-version-check -r python/requirements-test.txt
"$venv/bin/pip" install --disable-pip-version-check --progress-bar off ./python
"$venv/bin/python" -c "import maal_envs" || { echo "the binding did not install" >&2; exit 1; }
"$venv/bin/python" python/tests/test_envs.py
# TensorBoard's event files of a run, read back with the tensorboard package
"$venv/bin/python" python/tests/test_tensorboard.py
