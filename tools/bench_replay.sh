#!/usr/bin/env bash
# End-to-end accuracy and speed of the tracking pipeline on simulated KOKC
# departures: for each scenario, render the cameras' videos, replay them
# with cameras calibrated from the simulated GPS-truth flights, and compare
# the smoothed (and raw) 3-D track and the 2-D tracks with the truth. Then
# time the replay against decoding alone (ffmpeg -i FILE -f null -, the same
# files) and report the replay's peak memory.
#   tools/bench_replay.sh [BUILD_DIR] [SCENARIO ...]
# BUILD_DIR defaults to build/; scenarios to default seneca turn hard.
# Outputs go to out/bench/. Prints the numbers the README quotes.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
shift || true
scenarios=("$@")
[ ${#scenarios[@]} -eq 0 ] && scenarios=(default seneca turn hard)
bin=$build/deptrack
site=config/kokc_17r.toml
out=out/bench
mkdir -p "$out"

echo "== calibrating master and remote from the simulated GPS-truth flights"
$bin simulate --site "$site" --out "$out/calib" >/dev/null
for cam in master remote; do
  args=()
  for f in calib1 calib2 calib3; do
    args+=(--truth "$out/calib/${f}_truth.csv" --track "$out/calib/${f}_${cam}.csv")
  done
  $bin calibrate --site "$site" --camera "$cam" "${args[@]}" --estimate-clock-offset \
    --out "$out/$cam.toml" >/dev/null
done

for s in "${scenarios[@]}"; do
  d=$out/$s
  rm -rf "$d"
  echo
  echo "================ scenario: $s"
  $bin simulate --site "$site" --out "$d/sim" --video --departure "$s" | tail -n 3
  videos=(--video master="$d/sim/departure_master.avi" --video remote="$d/sim/departure_remote.avi")
  /usr/bin/time -f "%e %M" -o "$d/time.txt" \
    $bin replay --site "$site" --calib "$out/master.toml" --calib "$out/remote.toml" \
    "${videos[@]}" --out "$d/replay" --no-progress > "$d/replay.txt"
  cat "$d/replay.txt" | grep -v '^wrote'
  read -r replay_s peak_kb < "$d/time.txt"
  # Decoding alone, both files at once as the replay decodes them.
  /usr/bin/time -f "%e" -o "$d/decode.txt" bash -c "
    ffmpeg -v error -i '$d/sim/departure_master.avi' -f null - &
    ffmpeg -v error -i '$d/sim/departure_remote.avi' -f null - &
    wait"
  read -r decode_s < "$d/decode.txt"
  awk -v r="$replay_s" -v d="$decode_s" -v m="$peak_kb" 'BEGIN {
    printf "speed: replay %.2f s, ffmpeg decode of the same files %.2f s, ratio %.2f; peak memory %.0f MiB\n",
      r, d, r / d, m / 1024 }'
  for kind in smoothed filtered points; do
    echo "-- $kind track against the video-rate truth"
    $bin evaluate --site "$site" --points "$d/replay/$kind.csv" \
      --truth "$d/sim/departure_truth_video.csv" \
      --track2d master="$d/replay/master_track2d.csv" --track2d remote="$d/replay/remote_track2d.csv" \
      --frames master="$d/sim/departure_master.avi.stamps.csv" \
      --frames remote="$d/sim/departure_remote.avi.stamps.csv" --max-range 3000 ||
      echo "(evaluate: no 3-D point to compare in $kind)"
  done
done
