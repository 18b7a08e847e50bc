#!/usr/bin/env bash
# Create (or reuse) the virtual environment inside the checkout and install DELPHIS into it.
# Re-installs when pyproject.toml, setup.py or the list of compiled modules changed since the
# last install, and recompiles the simulator speed-ups when one of their sources was edited.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$here/.venv"
python="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  echo "setup: creating virtual environment in .venv" >&2
  "$python" -m venv "$venv"
fi
stamp="$venv/.delphis-installed"
installed() {
  echo "setup: $("$venv/bin/python" -c 'from delphis import build_info; print(build_info.summary())')" >&2
  touch "$stamp"
}
if [ ! -f "$stamp" ] || [ "$here/pyproject.toml" -nt "$stamp" ] || [ "$here/setup.py" -nt "$stamp" ] \
    || [ "$here/delphis/_compiled.py" -nt "$stamp" ]; then
  echo "setup: installing delphis and its dependencies into .venv (compiling the simulator speed-ups)" >&2
  "$venv/bin/python" -m pip install --quiet --upgrade pip
  "$venv/bin/python" -m pip install --quiet -e "$here[test]"
  installed
elif ! "$venv/bin/python" -m delphis.build_info >/dev/null 2>&1; then
  # A compiled module is older than its edited source: rebuild so the edit takes effect.
  echo "setup: recompiling the simulator speed-ups (their sources changed)" >&2
  "$venv/bin/python" -m pip install --quiet --no-deps -e "$here"
  installed
fi
