#!/usr/bin/env bash
# Set up .venv for this checkout: torch==2.13.0 first (the CPU build on this disk;
# a plain torch requirement would pull a multi-GB CUDA build), then the package with
# all its extras. Re-runs only when pyproject.toml changed. Safe to call every time.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
python_bin=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    echo "setup: creating .venv" >&2
    "$python_bin" -m venv .venv
fi
# pip's exit status is kept; only its noise about absent local index folders is dropped.
quiet_pip() {
    .venv/bin/python -m pip install --quiet --disable-pip-version-check "$@" 2> >(grep -v "^WARNING: Location" >&2)
}
stamp=.venv/.percussion-gym-setup
wanted=$(cat pyproject.toml scripts/setup_env.sh | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null || true)" != "$wanted" ]; then
    echo "setup: installing torch==2.13.0 and percussion-gym[all,dev] into .venv (about 2 minutes the first time)" >&2
    quiet_pip torch==2.13.0
    quiet_pip -e ".[all,dev]"
    .venv/bin/python -c "import percussion_gym, torch" # fail here, not later, if the install broke
    echo "$wanted" > "$stamp"
fi
