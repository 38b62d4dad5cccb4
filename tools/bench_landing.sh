#!/usr/bin/env bash
# The landing-aid algorithms on the report's scenario and on the robustness
# cases its §7.3 points at: lights not detected (10, 20, 30 %) and 1 px of
# pixel noise. Each case is a Monte Carlo of `deptrack landing-sim
# --algorithm all`; the tables go to out/landing/<case>.txt and JSON, and
# Table 7.2 (categories met) of every case into out/landing/summary.md.
#
# Usage: tools/bench_landing.sh [BUILD_DIR=build] [RUNS=100] [ROBUST_RUNS=30]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
runs=${2:-100}
robust_runs=${3:-30}
out=out/landing
mkdir -p "$out"
bin="$build/deptrack"
[ -x "$bin" ] || { echo "no $bin: build first (tools/test.sh or cmake --build $build)" >&2; exit 66; }

run_case() {  # name runs extra-options...
  local name=$1 n=$2
  shift 2
  local t0=$SECONDS
  "$bin" landing-sim --algorithm all --runs "$n" --json "$out/$name.json" "$@" > "$out/$name.txt"
  echo "$name: $n approaches per algorithm, $((SECONDS - t0)) s" >&2
}

run_case base "$runs"
run_case missing10 "$robust_runs" --missing 0.1
run_case missing20 "$robust_runs" --missing 0.2
run_case missing30 "$robust_runs" --missing 0.3
run_case noise1px "$robust_runs" --pixel-sigma 1

{
  echo "# Landing-aid algorithms: categories met (measured / report Table 7.2)"
  echo
  for c in base missing10 missing20 missing30 noise1px; do
    echo "## $c"
    echo
    echo '```'
    sed -n '/^Categories met/,$p' "$out/$c.txt"
    echo '```'
    echo
  done
} > "$out/summary.md"
echo "written $out/summary.md" >&2
