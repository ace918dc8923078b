#!/usr/bin/env bash
# Build the distributions as they would be published and check them: an abi3 wheel tagged
# manylinux2014 (linked with zig, so it runs on glibc >= 2.17), installed into a fresh virtual
# environment and imported from there, and an sdist that holds README.md and LICENSE.
set -euo pipefail
cd "$(dirname "$0")/.."
dist="$(realpath -m "${1:-target/dist-check}")"
rm -rf "$dist" && mkdir -p "$dist"
# the maturin of the test extra: its console script (python -m maturin looks for the script in
# the running interpreter's own scripts directory, which a venv over system packages lacks)
if command -v maturin >/dev/null; then maturin=(maturin); else maturin=(python3 -m maturin); fi
"${maturin[@]}" build --release --compatibility manylinux2014 --zig --out "$dist" --quiet
"${maturin[@]}" sdist --out "$dist" >/dev/null
wheel=$(ls "$dist"/*.whl)
sdist=$(ls "$dist"/*.tar.gz)
case "$(basename "$wheel")" in
  *-cp39-abi3-manylinux2014_x86_64*) ;;
  *) echo "unexpected wheel tag: $wheel" >&2; exit 1 ;;
esac
listing=$(tar -tzf "$sdist")
for f in README.md LICENSE pyproject.toml Cargo.lock; do
  grep -qx "[^/]*/$f" <<<"$listing" || { echo "sdist lacks $f" >&2; exit 1; }
done
venv="$dist/venv"
python3 -m venv --system-site-packages "$venv"
"$venv/bin/python" -m pip install --quiet --no-deps "$wheel"
(cd "$dist" && "$venv/bin/python" - <<'PY'
import headstab_gym, sys
from headstab_gym.mfpt import mfpt
assert headstab_gym.__file__.startswith(sys.prefix), headstab_gym.__file__  # the wheel, not the tree
r = mfpt("B", 0.03, "direct", episodes=20)
assert r.falls == 20 and 5 < r.estimate < 200, r
print(f"wheel ok: {headstab_gym.__file__}, Model B MFPT {r.estimate:.1f} at sigma 0.03")
PY
)
"$venv/bin/headstab" --version
echo "dist ok: $(basename "$wheel") $(basename "$sdist")"
