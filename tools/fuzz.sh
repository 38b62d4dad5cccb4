#!/usr/bin/env bash
# Fuzzes deptrack's parsers with libFuzzer (clang, ASan + UBSan).
#   tools/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]
# SECONDS_PER_TARGET defaults to 600; TARGETs default to every fuzz/*.cpp
# (site_toml tracker_toml calibration_toml track2d_csv truth_csv
# dissertation_csv stamps_csv points_csv utc). Builds build-fuzz with clang,
# runs the targets one after another (one core each; the machine is shared)
# on a scratch copy of fuzz/corpus/<target>/, and prints per target the
# executions, executions per second, new corpus units and findings
# (crash-/timeout-/oom-/leak- files, kept in the scratch folder it names).
# Exits 1 when anything was found. Not run by CI: CI replays the corpora and
# fuzz/crashes/ through tests/fuzz_regression_test.cpp.
# Environment: FUZZ_BUILD_DIR (default build-fuzz), FUZZ_JOBS (ninja -j, 2).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
seconds=${1:-600}
shift || true
if ! [[ "$seconds" =~ ^[0-9]+$ ]] || [ "$seconds" -lt 1 ]; then
  echo "fuzz.sh: SECONDS_PER_TARGET must be a positive integer, not '$seconds'" >&2
  exit 2
fi
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  for f in fuzz/*.cpp; do targets+=("$(basename "$f" .cpp)"); done
fi
for t in "${targets[@]}"; do
  if [ ! -f "fuzz/$t.cpp" ]; then
    echo "fuzz.sh: no fuzz target '$t' (no fuzz/$t.cpp)" >&2
    exit 2
  fi
done

# The project's packages, then clang and libFuzzer (Debian's clang 14), which
# only fuzzing needs, so tools/setup.sh does not install them for everyone.
bash tools/setup.sh
fuzz_packages=(clang libfuzzer-14-dev)
missing=()
for p in "${fuzz_packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -q
  $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

build=${FUZZ_BUILD_DIR:-build-fuzz}
echo "== build ($build, clang, -fsanitize=fuzzer,address,undefined)"
CC=clang CXX=clang++ cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DDEPTRACK_FUZZ=ON -DDEPTRACK_BUILD_TESTS=OFF -DDEPTRACK_BUILD_BENCH=OFF \
  $(command -v ccache >/dev/null && echo -DCMAKE_CXX_COMPILER_LAUNCHER=ccache) >/dev/null
ninja -C "$build" -j"${FUZZ_JOBS:-2}" "${targets[@]/#/fuzz_}"

scratch=$(mktemp -d "${TMPDIR:-/tmp}/deptrack-fuzz.XXXXXX")
echo "== scratch folder: $scratch"
found=0
summary=()
for t in "${targets[@]}"; do
  work="$scratch/$t"
  mkdir -p "$work/corpus" "$work/artifacts"
  if [ -d "fuzz/corpus/$t" ]; then cp -r "fuzz/corpus/$t/." "$work/corpus/"; fi
  before=$(find "$work/corpus" -type f | wc -l)
  dict=()
  if [ -f "fuzz/dict/$t.dict" ]; then dict=(-dict="$root/fuzz/dict/$t.dict"); fi
  echo "== $t: ${seconds} s, $before seed files"
  set +e
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:symbolize=1 \
    UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    "$build/fuzz_$t" "$work/corpus" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
    -max_len=16384 -print_final_stats=1 -artifact_prefix="$work/artifacts/" "${dict[@]}" \
    >"$work/log.txt" 2>&1
  rc=$?
  set -e
  after=$(find "$work/corpus" -type f | wc -l)
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$work/log.txt" | grep -o '[0-9]*$' |
    tail -1 || true)
  rate=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$work/log.txt" | grep -o '[0-9]*$' |
    tail -1 || true)
  findings=$(find "$work/artifacts" -type f \( -name 'crash-*' -o -name 'timeout-*' -o \
    -name 'oom-*' -o -name 'leak-*' \) | wc -l)
  if [ "$rc" -ne 0 ] && [ "$findings" -eq 0 ]; then findings=1; fi  # died without an artifact
  line=$(printf '%-18s %6s s  execs %10s  exec/s %7s  new units %5d  findings %d' "$t" \
    "$seconds" "${execs:-?}" "${rate:-?}" $((after - before)) "$findings")
  echo "$line"
  summary+=("$line")
  if [ "$findings" -ne 0 ]; then
    found=1
    echo "   log: $work/log.txt; inputs: $work/artifacts/"
    grep -m3 -E 'ERROR: |runtime error|==[0-9]+==|terminate called|what\(\)' "$work/log.txt" |
      sed 's/^/   /' || true
  fi
done
echo "== summary (new corpus units are in $scratch/<target>/corpus)"
printf '%s\n' "${summary[@]}"
if [ "$found" -ne 0 ]; then
  echo "fuzz.sh: findings above; fix them and add each input to fuzz/crashes/<target>/" >&2
  exit 1
fi
