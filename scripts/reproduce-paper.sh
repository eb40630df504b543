#!/usr/bin/env bash
# Reproduces the paper's four examples and regenerates docs/validation.md with its figures:
# the matrix and the page are configs/reproduce-paper.toml, run by `mstz reproduce`
# (docs/reproduce.md).
#
#   scripts/reproduce-paper.sh [--quick] [I|II|III|IV|all] [more mstz reproduce options]
#
# Default mode runs the shipped scenes (108-element cubes, Gmsh notched bars to 10 % with the
# cache). --quick runs the same examples on 48-element cubes with shorter programs and the
# 720-element structured notched bar to 4 %, in about 20 minutes on 2 cores. Finished runs are
# kept; an interrupted run resumes from its checkpoint. Run folders: runs/paper-<mode>/.
set -euo pipefail
cd "$(dirname "$0")/.."

args=()
for a in "$@"; do
    case "$a" in
        --quick) args+=(--mode quick) ;;
        all) ;;
        I | II | III | IV) args+=(--only "$a") ;;
        -h | --help) sed -n '2,11p' "$0"; exit 0 ;;
        *) args+=("$a") ;;
    esac
done
cargo build --release -q
exec ./target/release/mstz reproduce configs/reproduce-paper.toml "${args[@]}"
