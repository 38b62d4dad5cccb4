#!/usr/bin/env bash
# The live service under load, measured end to end:
#   deptrack run against three real 640x480 MJPEG cameras on loopback
#   (ffmpeg serving a rendered KOKC departure at 30 fps, as Axis cameras
#   serve multipart MJPEG, from just before the aircraft comes into view,
#   looped: one departure per loop), for RUN_S seconds after a warm-up.
# Prints
#   - CPU per pipeline stage from /proc/<pid>/task/*/stat (the threads are
#     named: src:<camera> reads and decodes, track:<camera>, fusion and
#     writer are our own work; everything else — the main loop, the health
#     endpoint, libraries' threads — is "other"), in % of one core;
#   - the latency from a frame's arrival to the 3-D state it made
#     (p50/p99 over the last 4096 states, from the status file);
#   - resident memory at the end of the warm-up and of the run, and its peak;
#   - frames delivered and dropped per camera, departures recorded.
# The third camera is the installation's side camera ([side_camera]: read,
# decoded to colour, its burst saved with each departure), fed the master's
# video. THIRD=tracked makes it a third tracked camera instead (a copy of
# the master's installation and calibration under the name "side"): the
# load of three trackers.
#
#   bash bench/service_load.sh [path/to/deptrack]     (default build-release/deptrack)
#   RUN_S=120 WARMUP_S=15 THIRD=tracked bash bench/service_load.sh
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${1:-build-release/deptrack}")
run_s=${RUN_S:-60}
warmup_s=${WARMUP_S:-10}
third=${THIRD:-side}
[[ $third == side || $third == tracked ]] || { echo "THIRD must be side or tracked" >&2; exit 2; }
py=/usr/bin/python3

work=$(mktemp -d /tmp/deptrack-load-XXXXXX)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT

free_port() { $py -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }

echo "== rendering the KOKC departure at 30 fps, 640x480"
"$bin" simulate --out "$work/sim" --video --frame-rate 30 > "$work/simulate.log" 2>&1
# From 5 s before the aircraft is first in the master's view to the end
# (it is 8 km out): each loop of the cameras is one departure.
start_s=$($py - "$work/sim/departure_master.avi.stamps.csv" <<'EOF'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
first = next(i for i, r in enumerate(rows) if r["visible"] == "1")
print(max(0.0, first / 30.0 - 5.0))
EOF
)
for cam in master remote; do
  ffmpeg -hide_banner -loglevel error -ss "$start_s" -i "$work/sim/departure_$cam.avi" -c:v copy \
    "$work/sim/clip_$cam.avi"
done

# A site with a third camera: the master's installation under another name.
$py - "$work" <<'EOF'
import re, sys
work = sys.argv[1]
site = open("config/kokc_17r.toml").read()
m = re.search(r'\[\[camera\]\]\nname = "master"\n(.*?)(?=\n\[\[|\Z)', site, re.S)
site += '\n[[camera]]\nname = "side"\n' + m.group(1) + "\n"
open(f"{work}/site.toml", "w").write(site)
cal = open(f"{work}/sim/true_master.toml").read()
open(f"{work}/side.toml", "w").write(cal.replace('name = "master"', 'name = "side"', 1))
EOF

declare -A video=([master]="$work/sim/clip_master.avi" [remote]="$work/sim/clip_remote.avi"
                  [side]="$work/sim/clip_master.avi")
declare -A calib=([master]="$work/sim/true_master.toml" [remote]="$work/sim/true_remote.toml"
                  [side]="$work/side.toml")
http_port=$(free_port)
{
  echo "[service]"
  echo "site = \"$work/site.toml\""
  echo "data_dir = \"$work/data\""
  echo "status_interval_s = 1.0"
  echo "http_port = $http_port"
  echo "[departure]"
  echo "end_after_s = 5.0"
  for cam in master remote side; do
    port=$(free_port)
    if [[ $cam == side && $third == side ]]; then
      echo "[side_camera]"
      echo "width = 640"
      echo "height = 480"
    else
      echo "[[camera]]"
      echo "name = \"$cam\""
      echo "calibration = \"${calib[$cam]}\""
    fi
    echo "url = \"http://127.0.0.1:$port/video.cgi\""
    ffmpeg -hide_banner -loglevel error -stream_loop -1 -re -i "${video[$cam]}" -c:v copy \
      -f mpjpeg -content_type "multipart/x-mixed-replace;boundary=ffmpeg" -listen 1 \
      "http://127.0.0.1:$port/video.cgi" > "$work/camera_$cam.log" 2>&1 &
    pids+=($!)
  done
} > "$work/deptrack.toml"

"$bin" run --config "$work/deptrack.toml" > "$work/service.log" 2>&1 &
service=$!
pids+=("$service")
status="$work/data/status.json"

echo "== deptrack run: warm-up ${warmup_s} s, then ${run_s} s measured"
sleep "$warmup_s"
if ! kill -0 "$service" 2>/dev/null; then
  echo "the service exited:" >&2
  cat "$work/service.log" >&2
  exit 1
fi

# utime+stime (clock ticks) per thread name.
sample() {
  for t in /proc/"$service"/task/*; do
    # comm may hold spaces: the fields after the closing parenthesis.
    stat=$(cat "$t/stat" 2>/dev/null) || continue
    comm=$(cat "$t/comm" 2>/dev/null) || continue
    rest=${stat##*) }
    read -r -a f <<< "$rest"
    echo "$comm ${f[11]} ${f[12]}"
  done
}
rss_kib() { awk "/^$1:/ {print \$2}" /proc/"$service"/status; }

sample > "$work/cpu0"
rss0=$(rss_kib VmRSS)
t0=$(date +%s.%N)
sleep "$run_s"
sample > "$work/cpu1"
t1=$(date +%s.%N)
rss1=$(rss_kib VmRSS)
hwm=$(rss_kib VmHWM)
cp "$status" "$work/status_end.json"

$py - "$work" "$t0" "$t1" "$(getconf CLK_TCK)" "$rss0" "$rss1" "$hwm" <<'EOF'
import collections, json, sys
work, t0, t1, hz, rss0, rss1, hwm = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), \
    int(sys.argv[4]), int(sys.argv[5]), int(sys.argv[6]), int(sys.argv[7])
def load(path):
    d = collections.Counter()
    for line in open(path):
        *name, u, s = line.split()
        d[" ".join(name)] += int(u) + int(s)
    return d
a, b = load(f"{work}/cpu0"), load(f"{work}/cpu1")
wall = t1 - t0
pct = {k: 100.0 * (b[k] - a.get(k, 0)) / hz / wall for k in b}
groups = collections.OrderedDict([("read+decode (src:*)", 0.0),
                                  ("side camera (side:*)", 0.0), ("tracking (track:*)", 0.0),
                                  ("fusion", 0.0), ("writer", 0.0), ("other", 0.0)])
for k, v in pct.items():
    if k.startswith("src:"): groups["read+decode (src:*)"] += v
    elif k.startswith("side:"): groups["side camera (side:*)"] += v
    elif k.startswith("track:"): groups["tracking (track:*)"] += v
    elif k == "fusion": groups["fusion"] += v
    elif k == "writer": groups["writer"] += v
    else: groups["other"] += v
print(f"CPU over {wall:.0f} s, % of one core")
for k in sorted(pct):
    print(f"  thread {k:<16} {pct[k]:6.1f}")
for k, v in groups.items():
    print(f"  {k:<22} {v:6.1f}")
own = groups["tracking (track:*)"] + groups["fusion"] + groups["writer"]
print(f"  our own work (tracking+fusion+writer) {own:.1f} % of one core; decoding {groups['read+decode (src:*)']:.1f} %; "
      f"side camera (read, decode to colour, its bursts) {groups['side camera (side:*)']:.1f} %")
s = json.load(open(f"{work}/status_end.json"))
lat = s.get("latency_ms", {})
print(f"latency frame arrival -> 3-D state: p50 {lat.get('p50')} ms, p99 {lat.get('p99')} ms "
      f"({lat.get('samples')} states measured)")
print(f"memory: RSS {rss0/1024:.1f} MiB after the warm-up, {rss1/1024:.1f} MiB at the end, "
      f"peak {hwm/1024:.1f} MiB")
for c in s.get("cameras", []):
    print(f"camera {c['name']} ({c.get('role')}): {c['state']}, {c['fps']:.1f} fps, {c['frames']} frames, "
          f"{c['frames_dropped']} dropped, {c['reconnects']} reconnects")
print(f"departures recorded: {s['departures']['total']}")
EOF
