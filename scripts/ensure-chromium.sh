#!/bin/sh
# Make sure Debian's chromium is installed at /usr/bin/chromium for the viewer's browser tests.
# Needs root (or sudo) the first time; does nothing when chromium is already there.
# Playwright drives this system browser: never run `playwright install`.
set -eu
if [ -x /usr/bin/chromium ]; then
    exit 0
fi
if [ "$(id -u)" -eq 0 ]; then
    SUDO=""
elif command -v sudo >/dev/null 2>&1; then
    SUDO="sudo"
else
    echo "ensure-chromium: /usr/bin/chromium is missing and this is not root; run: apt-get install -y chromium" >&2
    exit 1
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update
$SUDO apt-get install -y chromium
if [ ! -x /usr/bin/chromium ]; then
    echo "ensure-chromium: installed the chromium package but /usr/bin/chromium is still missing" >&2
    exit 1
fi
/usr/bin/chromium --version || true
