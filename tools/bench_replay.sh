#!/usr/bin/env bash
# End-to-end accuracy and speed of the tracking pipeline on simulated KOKC
# departures: for each scenario, render the cameras' videos, replay them
# with cameras calibrated from the simulated GPS-truth flights, and compare
# the smoothed (and raw) 3-D track and the 2-D tracks with the truth. Then
# time the replay against decoding alone (ffmpeg -i FILE -f null -, the same
# files, both at once as the replay decodes them) and report the replay's
# peak memory. Last, the same speed comparison on short clips of other image
# sizes and codecs (MJPEG .avi and H.264 .mp4 at 640x480, 1280x720 and
# 1920x1080, rendered by `deptrack simulate` with the site's cameras given
# that sensor size and the same field of view, replayed with the true
# cameras).
#   tools/bench_replay.sh [BUILD_DIR] [SCENARIO ...]
# BUILD_DIR defaults to build/; scenarios to default seneca turn hard
# ("none": only the size/codec table).
# Environment:
#   BENCH_OUT      output folder (default out/bench)
#   BENCH_SIZES    sizes of the speed table (default "640x480 1280x720 1920x1080", "" for none)
#   BENCH_CODECS   codecs of the speed table (default "mjpg h264")
#   BENCH_SECONDS  length of the speed table's clips, seconds (default 40)
#   BENCH_REPEAT   runs of each timing; the fastest counts (default 3)
# Every timing prints wall time and CPU time (user + system) of the replay
# and of ffmpeg, and both ratios: on a shared machine the wall ratio depends
# on what else runs, the CPU ratio much less.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
shift || true
scenarios=("$@")
[ ${#scenarios[@]} -eq 0 ] && scenarios=(default seneca turn hard)
[ "${scenarios[0]}" = none ] && scenarios=()
bin=$build/deptrack
site=config/kokc_17r.toml
out=${BENCH_OUT:-out/bench}
sizes=${BENCH_SIZES-640x480 1280x720 1920x1080}
codecs=${BENCH_CODECS:-mjpg h264}
clip_s=${BENCH_SECONDS:-40}
repeat=${BENCH_REPEAT:-3}
mkdir -p "$out"

# speed LABEL OUT_DIR CALIB_MASTER CALIB_REMOTE VIDEO_MASTER VIDEO_REMOTE
# Replays the two videos and decodes them with ffmpeg, $repeat times each
# (alternating), and prints the fastest of each and their ratios.
speed() {
  local label=$1 dir=$2 cm=$3 cr=$4 vm=$5 vr=$6
  local best_r="" best_d="" cpu_r="" cpu_d="" peak=""
  for ((k = 0; k < repeat; k++)); do
    /usr/bin/time -f "%e %U %S %M" -o "$dir/time.txt" \
      "$bin" replay --site "${SITE_FOR_SPEED:-$site}" --calib "$cm" --calib "$cr" \
      --video master="$vm" --video remote="$vr" --out "$dir/replay" --no-progress > "$dir/replay.txt"
    read -r e u s m < "$dir/time.txt"
    if [ -z "$best_r" ] || awk -v a="$e" -v b="$best_r" 'BEGIN { exit !(a < b) }'; then
      best_r=$e
      cpu_r=$(awk -v u="$u" -v s="$s" 'BEGIN { print u + s }')
      peak=$m
    fi
    /usr/bin/time -f "%e %U %S" -o "$dir/decode.txt" bash -c "
      ffmpeg -v error -i '$vm' -f null - &
      ffmpeg -v error -i '$vr' -f null - &
      wait"
    read -r e u s < "$dir/decode.txt"
    if [ -z "$best_d" ] || awk -v a="$e" -v b="$best_d" 'BEGIN { exit !(a < b) }'; then
      best_d=$e
      cpu_d=$(awk -v u="$u" -v s="$s" 'BEGIN { print u + s }')
    fi
  done
  awk -v l="$label" -v r="$best_r" -v d="$best_d" -v cr="$cpu_r" -v cd="$cpu_d" -v m="$peak" \
    -v n="$repeat" 'BEGIN {
    printf "speed: %s: replay %.2f s (cpu %.2f s), ffmpeg decode of the same files %.2f s (cpu %.2f s), ratio %.2f (cpu %.2f); peak memory %.0f MiB; fastest of %d\n",
      l, r, cr, d, cd, r / d, cr / cd, m / 1024, n }'
}

if [ ${#scenarios[@]} -gt 0 ]; then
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
fi

for s in "${scenarios[@]}"; do
  d=$out/$s
  rm -rf "$d"
  echo
  echo "================ scenario: $s"
  $bin simulate --site "$site" --out "$d/sim" --video --departure "$s" | tail -n 3
  mkdir -p "$d"
  speed "$s 640x480 mjpg" "$d" "$out/master.toml" "$out/remote.toml" \
    "$d/sim/departure_master.avi" "$d/sim/departure_remote.avi"
  grep -v '^wrote' "$d/replay.txt"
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

# Other sensor sizes and codecs: the site's cameras with W x H pixels of
# 5 um x 640 / W (the same field of view), aimed at the same place.
for size in $sizes; do
  w=${size%x*}
  h=${size#*x}
  pitch=$(awk -v w="$w" 'BEGIN { printf "%.6f", 5.0 * 640 / w }')
  aim_u=$(awk -v w="$w" 'BEGIN { printf "%.1f", w / 2 }')
  aim_v=$(awk -v h="$h" 'BEGIN { printf "%.1f", 440.0 / 480 * h }')
  for codec in $codecs; do
    d=$out/speed-$size-$codec
    rm -rf "$d"
    mkdir -p "$d"
    sed -e "s/^image_width = .*/image_width = $w/" -e "s/^image_height = .*/image_height = $h/" \
      -e "s/^pixel_pitch_um = .*/pixel_pitch_um = $pitch/" -e "s/^aim_u_px = .*/aim_u_px = $aim_u/" \
      -e "s/^aim_v_px = .*/aim_v_px = $aim_v/" "$site" > "$d/site.toml"
    ext=avi
    [ "$codec" = h264 ] && ext=mp4
    echo
    echo "================ speed: ${size} ${codec}, ${clip_s} s of the default departure"
    $bin simulate --site "$d/site.toml" --out "$d/sim" --video --codec "$codec" \
      --video-seconds "$clip_s" | grep "departure_" || true
    SITE_FOR_SPEED=$d/site.toml speed "$size $codec" "$d" "$d/sim/true_master.toml" \
      "$d/sim/true_remote.toml" "$d/sim/departure_master.$ext" "$d/sim/departure_remote.$ext"
    grep -E '^(camera|master|remote|wall)' "$d/replay.txt"
  done
done
