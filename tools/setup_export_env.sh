#!/usr/bin/env bash
# Creates the Python environment used by tools/export_body_model.py (about 6 GB: torch ships CUDA
# libraries even though the export runs on CPU).
#   tools/setup_export_env.sh [VENV_DIR]      (default: .venv-export in the repository root)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
venv=${1:-$here/../.venv-export}
python3 -m venv "$venv"
"$venv/bin/pip" install -q -r "$here/requirements-export.txt"
"$venv/bin/pip" install -q --no-deps anny==0.6.2
echo "ready: $venv/bin/python tools/export_body_model.py"
