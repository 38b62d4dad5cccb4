#!/usr/bin/env bash
# The tracker measured on installations, not on one: for every entry of the
# scenario matrix (deptrack simulate --list-matrix), simulate the
# installation's calibration flights and render its departure videos, fit
# both cameras from the flights, replay the videos, and compare the smoothed
# track and the 2-D tracks with the truth. Prints, per entry, continuity per
# camera in range bands, the first and last tracked range beside the first
# and last range at which the aircraft is wholly in view, the smoothed
# track's SD and RMS to 3 km beside the Cramér-Rao σ of the geometry at
# 3 km, the fraction of errors inside the reported 3σ per axis, and false
# tracks; then one summary table.
#   tools/bench_matrix.sh [BUILD_DIR] [ENTRY ...]
# BUILD_DIR defaults to build-release/ (built by tools/demo.sh), entries to
# all of them. Outputs go to out/matrix/<entry>/; the per-entry report is
# out/matrix/<entry>/report.txt and the summary out/matrix/summary.md.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-release}
shift || true
bin=$build/deptrack
entries=("$@")
if [ ${#entries[@]} -eq 0 ]; then
  mapfile -t entries < <($bin simulate --list-matrix | awk 'NR > 1 { print $1 }')
fi
out=out/matrix
mkdir -p "$out"
summary=$out/summary.md
{
  echo "| entry | first/last wholly in view (km), master | first/last tracked (km), master | continuity master 0.3–1/1–2/2–3/3–5 km | continuity remote | smoothed H SD / RMS (m) | V SD / RMS (m) | CRB σ_along at 3 km (m) | inside 3σ along/cross/height | false tracks (of them fused) |"
  echo "|---|---|---|---|---|---|---|---|---|---|"
} > "$summary.tmp"

for e in "${entries[@]}"; do
  d=$out/$e
  rm -rf "$d"
  mkdir -p "$d"
  echo
  echo "================ scenario matrix entry: $e"
  t0=$(date +%s)
  $bin simulate --matrix "$e" --out "$d/sim" --video > "$d/simulate.txt"
  grep -E "^scenario|frames" "$d/simulate.txt" || true
  site=$d/sim/site.toml
  [ -f "$site" ] || site=config/kokc_17r.toml
  ok=1
  for cam in master remote; do
    args=()
    for f in calib1 calib2 calib3; do
      args+=(--truth "$d/sim/${f}_truth.csv" --track "$d/sim/${f}_${cam}.csv")
    done
    if ! $bin calibrate --site "$site" --camera "$cam" "${args[@]}" --estimate-clock-offset \
      --out "$d/$cam.toml" > "$d/calibrate_$cam.txt" 2>&1; then
      echo "calibration of $cam failed:"
      tail -n 5 "$d/calibrate_$cam.txt"
      ok=0
    fi
  done
  if [ $ok -eq 0 ]; then
    echo "| $e | calibration failed | | | | | | | | |" >> "$summary.tmp"
    continue
  fi
  ext=avi
  [ -f "$d/sim/departure_master.mp4" ] && ext=mp4
  $bin replay --site "$site" --calib "$d/master.toml" --calib "$d/remote.toml" \
    --video master="$d/sim/departure_master.$ext" --video remote="$d/sim/departure_remote.$ext" \
    --out "$d/replay" --no-progress > "$d/replay.txt" 2>&1 || {
    echo "replay failed:"
    tail -n 5 "$d/replay.txt"
    echo "| $e | replay failed | | | | | | | | |" >> "$summary.tmp"
    continue
  }
  $bin evaluate --site "$site" --points "$d/replay/smoothed.csv" \
    --truth "$d/sim/departure_truth_video.csv" \
    --track2d master="$d/replay/master_track2d.csv" --track2d remote="$d/replay/remote_track2d.csv" \
    --frames master="$d/sim/departure_master.$ext.stamps.csv" \
    --frames remote="$d/sim/departure_remote.$ext.stamps.csv" --max-range 3000 \
    > "$d/report.txt" 2>&1 || echo "(evaluate: no 3-D point to compare)" >> "$d/report.txt"
  # The Cramér-Rao σ_along of the nominal geometry at 3 km, 50 m up.
  crb=$($bin plan --site "$site" --heights 50 --range-step 500 2>/dev/null |
    awk '/Cramér-Rao σ_along/ { t = 1 } t && $1 == "3000" { gsub(/\*/, "", $2); print $2; exit }')
  echo "Cramér-Rao σ_along at 3 km, 50 m above the runway: ${crb:-?} m" >> "$d/report.txt"
  cat "$d/report.txt"
  echo "($(($(date +%s) - t0)) s)"
  awk -v e="$e" -v crb="${crb:-?}" '
    /^overall:/ { h = $4 " / " $7; v = $11 " / " $14; gsub(/[,;]/, "", h); gsub(/[,;]/, "", v) }
    /inside the reported 3σ/ { cov = $0; sub(/.*3σ[^:]*: */, "", cov) }
    /^continuity by range/ { bands = 1 }
    bands && /^\| master \|/ { split($0, a, "|"); cm = a[3] "/" a[4] "/" a[5] "/" a[6]; fm = a[7]; tm = a[8] }
    bands && /^\| remote \|/ { split($0, a, "|"); cr = a[3] "/" a[4] "/" a[5] "/" a[6] }
    /^continuity \(worst camera\)/ { ft = $0; sub(/.*false tracks /, "", ft); sub(/ of them taken by the fusion\)/, " fused)", ft) }
    END { printf "| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |\n", e, fm, tm, cm, cr, h, v, crb, cov, ft }
  ' "$d/report.txt" >> "$summary.tmp"
done
mv "$summary.tmp" "$summary"
echo
echo "================ summary ($summary)"
cat "$summary"
