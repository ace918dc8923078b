#!/usr/bin/env bash
# Install everything and run every check: Rust format/lint/tests (the long `#[ignore]`d
# validations too), then the Python package's lint and tests (the default run, then the slow
# validations selected by `-m slow`), then the distributions (manylinux2014 abi3 wheel installed
# in a fresh venv, sdist contents).
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet --upgrade pip
python3 -m pip install --quiet -e ".[test]" -c constraints.txt
cargo fmt --all --check
cargo clippy --all-targets -p headstab -- -D warnings
cargo clippy -p headstab --features python -- -D warnings
cargo test --release -p headstab
cargo test --release -p headstab -- --ignored
RUSTDOCFLAGS="-D warnings" cargo doc -p headstab --no-deps --quiet
python3 -m ruff check headstab_gym tests benchmarks agents
python3 -m ruff format --check headstab_gym tests benchmarks agents
python3 -m pytest -q --durations=10
python3 -m pytest -q -m slow --durations=5
bash scripts/check_dist.sh
