#!/usr/bin/env bash
# The departure analysis measured against the truth: for every scenario
# matrix entry already run by tools/bench_matrix.sh (out/matrix/<entry>/),
# analyse the replayed departure and its video-rate truth the same way
# (`deptrack analyze --truth`), and print, per figure, the tracked value
# with its σ beside the truth's, and the difference in σ; then the share of
# figures whose difference is inside 3σ.
#   tools/bench_analysis.sh [BUILD_DIR] [ENTRY ...]
# BUILD_DIR defaults to build-release/; entries to every out/matrix/*/
# with a replay. Results: out/matrix/<entry>/analysis/, the table
# out/matrix/analysis.md.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-release}
shift || true
bin=$build/deptrack
entries=("$@")
if [ ${#entries[@]} -eq 0 ]; then
  for d in out/matrix/*/replay/departures; do
    e=${d#out/matrix/}
    entries+=("${e%%/*}")
  done
fi
for e in "${entries[@]}"; do
  d=out/matrix/$e
  site=$d/sim/site.toml
  [ -f "$site" ] || site=config/kokc_17r.toml
  rm -rf "$d/analysis"
  for dep in "$d"/replay/departures/*/; do
    $bin analyze "$dep" --site "$site" --truth "$d/sim/departure_truth_video.csv" \
      --out "$d/analysis" > "$d/analysis.txt" 2>&1 || echo "$e: analyze failed (see $d/analysis.txt)"
    break  # the departure; later folders would be false tracks
  done
done
/usr/bin/python3 - "${entries[@]}" <<'PY' | tee out/matrix/analysis.md
import glob, json, math, sys
inside = total = 0
print("| entry | figure | tracked | σ | truth | tracked − truth (σ) | verdict tracked / truth |")
print("|---|---|---:|---:|---:|---:|---|")
for e in sys.argv[1:]:
    for path in sorted(glob.glob(f"out/matrix/{e}/analysis/*/analysis.json")):
        a = json.load(open(path))
        truth = {f["key"]: f for f in a.get("truth", {}).get("figures", [])}
        for f in a["figures"]:
            t = truth.get(f["key"])
            if f["value"] is None or t is None or t["value"] is None:
                continue
            diff = f["value"] - t["value"]
            z = abs(diff) / f["sigma"] if f["sigma"] else math.inf
            total += 1
            inside += z <= 3
            print(f"| {e} | {f['key']} ({f['unit']}) | {f['value']:.1f} | {f['sigma']:.1f} | "
                  f"{t['value']:.1f} | {diff:+.1f} ({z:.1f}) | {f['verdict']} / {t['verdict']} |")
print()
print(f"figures inside 3σ of the truth's: {inside} of {total}"
      + (f" ({100.0 * inside / total:.1f} %)" if total else ""))
PY
