#!/usr/bin/env bash
# The wheel installed into a site-packages nobody may write, run by a user whose home cannot
# be written either: the main job runs, says once that the kernels compile (cached in a private
# folder of the temporary folder), and shows no traceback. Needs root (to switch to nobody)
# and a Python that user can run; skipped otherwise.
set -euo pipefail
wheel="$1"
repo="$(cd "$(dirname "$0")/.." && pwd)"
python=/usr/bin/python3
if [ "$(id -u)" != 0 ] || ! command -v setpriv >/dev/null || ! [ -x "$python" ] \
        || ! "$python" -m venv --help >/dev/null 2>&1; then
    echo "skipped: needs root, setpriv and $python with venv"
    exit 0
fi
place="$(mktemp -d)"
chmod 755 "$place"
"$python" -m venv "$place/venv"
if ! "$place/venv/bin/python" -m pip install --quiet "$wheel"; then
    echo "skipped: cannot install the wheel's dependencies for $python"
    exit 0
fi
chmod -R a-w "$place/venv"
mkdir "$place/out" "$place/tmp" && chmod 777 "$place/out" "$place/tmp"
as_nobody() {
    (cd "$place/out" && setpriv --reuid=nobody --regid=nogroup --clear-groups \
        env -i PATH=/usr/bin:/bin HOME=/nonexistent TMPDIR="$place/tmp" "$@")
}
as_nobody "$place/venv/bin/obscurance" run "$repo/sample_dems/jacksboro.tif" first.tif \
    2> "$place/first.log"
as_nobody "$place/venv/bin/obscurance" run "$repo/sample_dems/jacksboro.tif" second.tif \
    2> "$place/second.log"
cat "$place/first.log"
fail() { echo "read-only install: $1"; exit 1; }
grep -q "compiling the numba kernels once" "$place/first.log" || fail "no compile notice"
if grep -q "compiling" "$place/second.log"; then fail "compiled again"; fi
if grep -q Traceback "$place/first.log" "$place/second.log"; then fail "a traceback"; fi
test -s "$place/out/first.tif" && test -s "$place/out/second.tif" || fail "no output"
test -d "$place/tmp/obscurance-$(id -u nobody)" || fail "no cache in the temporary folder"
chmod -R u+w "$place/venv" && rm -rf "$place"
echo "read-only install: ok (compiled once into the temporary folder, then loaded)"
