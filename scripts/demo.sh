#!/usr/bin/env bash
# `make demo`: the main job on a bundled example scene; prints where its outputs are.
set -euo pipefail
cd "$(dirname "$0")/.."
.venv/bin/sonofem validate examples/breast_tumour.json
