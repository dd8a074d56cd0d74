#!/usr/bin/env bash
# Makes (or brings up to date) train/.venv for one pipeline: its pinned requirements and this
# project, editable, so that `python -m policy.train_policy` and friends run from anywhere.
#
#   train/setup-venv.sh policy      # the learned policy's pipeline
#   train/setup-venv.sh detector    # the detector's (Ultralytics; includes the policy's)
#   train/setup-venv.sh test        # the policy's and pytest: what `pytest train/tests` needs
#
# Idempotent: a requirements file already installed (its hash in .venv/.installed-*) is not
# installed again. The torch wheel on PyPI brings CUDA libraries (about 3 GB in all); CPU is
# what runs here.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
what="${1:?usage: train/setup-venv.sh policy|detector|test}"
req="$here/requirements-$what.txt"
[[ -f "$req" ]] || { echo "setup-venv: no $req (policy, detector or test)" >&2; exit 2; }
venv="$here/.venv"
if [[ ! -x "$venv/bin/python" ]]; then
  echo "setup-venv: creating $venv" >&2
  python3 -m venv "$venv"
fi
# The hash covers the file and those it includes (-r).
stamp="$venv/.installed-$what"
hash=$(cat "$req" "$here"/requirements-policy.txt "$here/pyproject.toml" | sha256sum | cut -d' ' -f1)
if [[ -f "$stamp" && "$(cat "$stamp")" == "$hash" ]]; then
  echo "setup-venv: $what requirements already installed" >&2
  exit 0
fi
echo "setup-venv: installing $(basename "$req") and the project into $venv" >&2
"$venv/bin/pip" install --quiet --disable-pip-version-check --upgrade pip
"$venv/bin/pip" install --quiet --disable-pip-version-check -r "$req"
"$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e "$here"
echo "$hash" > "$stamp"
