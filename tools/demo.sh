#!/usr/bin/env bash
# Sets everything up and runs deptrack's main job on a built-in default:
# a simulated KOKC 17R data set (three GPS-truth calibration flights with
# turns, and a departure recorded as video by the master and remote
# cameras) is calibrated, the departure videos are replayed through the
# tracking pipeline with the fitted cameras, and the smoothed 3-D track and
# the 2-D tracks are compared with the truth; the departure is then held
# against the departure criteria and reported. The replay is told the
# departing type (a 737), so positions refer to its reference point.
# Output files go to out/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."

bash tools/setup.sh
DEPTRACK_BUILD_TYPE=Release bash tools/build.sh build-release -DDEPTRACK_BUILD_TESTS=OFF -DDEPTRACK_BUILD_BENCH=OFF
bin=build-release/deptrack
site=config/kokc_17r.toml
out=out/demo
rm -rf "$out"
mkdir -p "$out"

echo
echo "== 1. installation geometry (deptrack geo)"
$bin geo --site "$site"

echo
echo "== 2. simulated calibration flights and departure videos (deptrack simulate --video)"
$bin simulate --site "$site" --out "$out/sim" --video

for cam in master remote; do
  echo
  echo "== 3. calibrate the $cam camera from the three GPS-truth flights (deptrack calibrate)"
  args=()
  for f in calib1 calib2 calib3; do
    args+=(--truth "$out/sim/${f}_truth.csv" --track "$out/sim/${f}_${cam}.csv")
  done
  $bin calibrate --site "$site" --camera "$cam" "${args[@]}" --estimate-clock-offset \
    --out "$out/$cam.toml"
done

echo
echo "== 4. replay the departure videos: track, fuse, smooth (deptrack replay)"
$bin replay --site "$site" --calib "$out/master.toml" --calib "$out/remote.toml" --aircraft-type 737 \
  --video master="$out/sim/departure_master.avi" --video remote="$out/sim/departure_remote.avi" \
  --out "$out/replay"

echo
echo "== 5. compare the smoothed track and the 2-D tracks with the truth (deptrack evaluate)"
$bin evaluate --site "$site" --points "$out/replay/smoothed.csv" \
  --truth "$out/sim/departure_truth_video.csv" \
  --track2d master="$out/replay/master_track2d.csv" --track2d remote="$out/replay/remote_track2d.csv" \
  --frames master="$out/sim/departure_master.avi.stamps.csv" \
  --frames remote="$out/sim/departure_remote.avi.stamps.csv"

echo
echo "== 6. hold the departure against the TERPS departure criteria, beside its truth (deptrack analyze)"
$bin analyze "$out/replay/departures" --config config/analysis.toml \
  --truth "$out/sim/departure_truth_video.csv" --out "$out/analysis"

echo
echo "== 7. plots, summary table and HTML page (deptrack report)"
$bin report "$out/analysis" --out "$out/report"

echo
echo "files: $out/ (the report: $out/report/index.html)"
