#!/bin/sh
# The Debian packages cardswipe-drake needs, installed only when missing (the README's one-line commands run this
# first, and so does .ci/run through them):
#   always  python3-venv  when python3 cannot `import ensurepip` (Debian ships venv's pip separately)
#   --test  chromium      when /usr/bin/chromium is missing (tests/browser.py drives Debian's chromium; no browser
#                         is ever downloaded)
#           graphviz      when `dot` is not on the PATH (the diagram test draws an SVG)
# Usage: sh scripts/system_packages.sh [--test] [--dry-run]
#   --dry-run  print what is missing and the apt-get commands, let apt-get simulate the install (-s, no root
#              needed, nothing changes), and exit 0.
# Needs root or sudo only when something is missing. Exit status: 0 all present (or installed, or a dry run);
# 1 something is missing and cannot be installed here (no apt-get, no root and no sudo) or apt-get failed.
# CHROMIUM_PATH and PYTHON override where chromium and which python3 are looked for (for a dry run's test).
set -eu

test_packages=no
dry_run=no
for arg in "$@"; do
  case "$arg" in
    --test) test_packages=yes ;;
    --dry-run) dry_run=yes ;;
    *) echo "system_packages.sh: unknown option '$arg' (expected --test and/or --dry-run)" >&2; exit 2 ;;
  esac
done

chromium_path="${CHROMIUM_PATH:-/usr/bin/chromium}"
python="${PYTHON:-python3}"
missing=""
if ! "$python" -c 'import ensurepip' >/dev/null 2>&1; then
  missing="$missing python3-venv"
fi
if [ "$test_packages" = yes ]; then
  [ -x "$chromium_path" ] || missing="$missing chromium"
  command -v dot >/dev/null 2>&1 || missing="$missing graphviz"
fi

if [ -z "$missing" ]; then
  echo "[setup] system packages present, nothing to install"
  exit 0
fi
missing="${missing# }"
echo "[setup] missing Debian packages: $missing"

if ! command -v apt-get >/dev/null 2>&1; then
  echo "[setup] no apt-get here: install $missing with this system's package manager, then run again" >&2
  [ "$dry_run" = yes ] && exit 0
  exit 1
fi

if [ "$(id -u)" -eq 0 ]; then
  as_root=""
elif command -v sudo >/dev/null 2>&1; then
  as_root="sudo"
else
  echo "[setup] need root (or sudo) for: apt-get install -y $missing" >&2
  [ "$dry_run" = yes ] && exit 0
  exit 1
fi

if [ "$dry_run" = yes ]; then
  echo "[setup] would run: ${as_root:+$as_root }apt-get update -qq && ${as_root:+$as_root }apt-get install -y -qq $missing"
  # apt-get's own simulation: resolves the names against the package lists, installs nothing.
  # shellcheck disable=SC2086
  apt-get install -s $missing | grep -E '^(Inst|Conf) |is already the newest version' || true
  exit 0
fi

export DEBIAN_FRONTEND=noninteractive
echo "[setup] ${as_root:+$as_root }apt-get install -y $missing"
$as_root apt-get update -qq
# shellcheck disable=SC2086
$as_root apt-get install -y -qq $missing >/dev/null
echo "[setup] installed: $missing"
