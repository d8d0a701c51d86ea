#!/usr/bin/env bash
# Fail early, with the reason, where the ROS 2 Jazzy PyPI wheels do not exist.
py=${1:-python3}
if ! command -v "$py" >/dev/null 2>&1; then
  echo "error: $py not found: install CPython 3.10-3.13 (Debian 12: apt-get install python3 python3-venv)" >&2
  exit 2
fi
arch=$(uname -m)
if [ "$arch" != "x86_64" ]; then
  echo "error: the ROS 2 Jazzy PyPI wheels exist for x86_64 only (this machine: $arch)." >&2
  echo "       Use a ROS 2 Jazzy install instead: see README, 'With ROS 2 Jazzy installed'." >&2
  exit 2
fi
if ! "$py" -c 'import sys; sys.exit(0 if (3, 10) <= sys.version_info[:2] <= (3, 13) else 1)'; then
  echo "error: $("$py" --version 2>&1) found; the ROS 2 Jazzy PyPI wheels need CPython 3.10-3.13." >&2
  echo "       Point PYTHON at one, e.g. make test PYTHON=python3.11" >&2
  exit 2
fi
if ! "$py" -c 'import venv, ensurepip' >/dev/null 2>&1; then
  echo "error: $py has no venv/ensurepip (Debian: apt-get install python3-venv)" >&2
  exit 2
fi
