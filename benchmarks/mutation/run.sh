#!/usr/bin/env bash
# Mutation testing of the numeric and study core with cosmic-ray, as a benchmark (not
# in CI). Runs in a throw-away clone, never in the checkout it is started from:
#
#   bash benchmarks/mutation/run.sh [WORKDIR] [MODULE ...]
#
# WORKDIR (default /tmp/hammerstudy-mutation) gets a clone of this checkout's HEAD (with
# MUTATION_TESTS_FROM_WORKTREE=1, this checkout's tests/ copied over it), a venv that sees this
# checkout's venv packages plus cosmic-ray, one session per module (configs/*.toml
# with the test selection of selections.sh), thinned by sample.py, run under nice -n 10.
# Reports: WORKDIR/reports/<module>.txt (cr-report) and WORKDIR/reports/summary.txt.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
REPO="$(cd "$HERE/../.." && pwd)"
WORK="${1:-/tmp/hammerstudy-mutation}"
shift || true
source "$HERE/selections.sh"
MODULES="${*:-$ORDER}"
SEED="${MUTATION_SEED:-18}"

if [ ! -d "$WORK/clone" ]; then
  git clone -q "$REPO" "$WORK/clone"
fi
if [ "${MUTATION_TESTS_FROM_WORKTREE:-0}" = 1 ]; then  # uncommitted tests count too
  rsync -a --delete "$REPO/tests/" "$WORK/clone/tests/"
fi
if [ ! -x "$WORK/venv/bin/cosmic-ray" ]; then
  python3 -m venv "$WORK/venv"
  site="$("$WORK/venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
  main_site="$("$REPO/.venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
  echo "$WORK/clone" > "$site/aa_clone.pth"          # the clone's package first
  echo "$main_site" > "$site/zz_checkout_venv.pth"   # then the project's dependencies
  "$WORK/venv/bin/pip" install -q "cosmic-ray==8.7.0"
fi
export PATH="$WORK/venv/bin:$PATH"
cd "$WORK/clone"
mkdir -p "$WORK/sessions" "$WORK/reports"
for name in $MODULES; do
  git checkout -q -- hammerstudy   # a run killed mid-mutant leaves its mutant in place
  config="$WORK/sessions/$name.toml"
  session="$WORK/sessions/$name.sqlite"
  sed -e "s|@MODULE@|${MODULE[$name]}|" -e "s|@TESTS@|$PYTEST ${SELECTION[$name]}|" \
    "$HERE/configs/template.toml" > "$config"
  if [ ! -f "$session" ]; then
    cosmic-ray init "$config" "$session"
    python "$HERE/sample.py" "$session" --keep "${KEEP[$name]}" --seed "$SEED" \
      | tee "$WORK/reports/$name.sample.txt"
  fi
  # the selection must pass on the unmutated code, or every mutant would count as killed
  if ! eval "$PYTEST ${SELECTION[$name]}" > "$WORK/reports/$name.baseline.txt" 2>&1; then
    echo "$name: the test selection fails without a mutant: see $WORK/reports/$name.baseline.txt"
    exit 1
  fi
  start=$(date +%s)
  nice -n 10 cosmic-ray exec "$config" "$session"
  echo "$name: $(( $(date +%s) - start )) s" >> "$WORK/reports/wall.txt"
  cr-report --show-pending "$session" > "$WORK/reports/$name.txt" || true
  git checkout -q -- hammerstudy   # cosmic-ray restores each mutant; make sure
done
python "$HERE/summary.py" "$WORK/sessions" | tee "$WORK/reports/summary.txt"
