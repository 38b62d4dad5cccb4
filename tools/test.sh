#!/usr/bin/env bash
# Sets everything up and runs the whole test suite, the way CI does:
#   1. installs the Debian packages (tools/setup.sh, idempotent);
#   2. checks formatting of our sources with clang-format;
#   3. builds and runs every test (build/);
#   4. builds and runs every test again under AddressSanitizer +
#      UndefinedBehaviorSanitizer (build-asan/).
# Set DEPTRACK_SKIP_ASAN=1 to skip step 4 during development.
set -euo pipefail
cd "$(dirname "$0")/.."

bash tools/setup.sh

echo "== clang-format check"
mapfile -t sources < <(git ls-files 'src/*.cpp' 'src/*.hpp' 'include/*.hpp' 'tests/*.cpp' 'tests/*.hpp' 'bench/*.cpp' 'fuzz/*.cpp' 'fuzz/*.hpp')
if ! clang-format --dry-run --Werror "${sources[@]}"; then
  echo "clang-format: the files above need 'clang-format -i'" >&2
  exit 1
fi

# -g1 (line tables only) rather than -g: test failures and sanitizer
# reports still name file and line, and the two builds compile in well
# under the time full debug information costs (one heavy file: 27 s against
# 71 s of wall time on this 2-core machine).
lines_only=("-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O2 -g1 -DNDEBUG")
echo "== build (RelWithDebInfo, line tables)"
bash tools/build.sh build "${lines_only[@]}"
echo "== tests"
ctest --test-dir build --output-on-failure -j"$(nproc)"

if [ "${DEPTRACK_SKIP_ASAN:-0}" != "1" ]; then
  echo "== build (ASan+UBSan)"
  # RelWithDebInfo, not Debug: with a Debug build ASan reported a bad free
  # inside Debian's ceres::Covariance (likely Eigen inline code built two
  # ways, ours and Ceres's); the RelWithDebInfo build runs clean.
  # A unity build of the library (DEPTRACK_UNITY, CMakeLists.txt): the
  # sanitizer build was most of the test command's time.
  DEPTRACK_BUILD_TYPE=RelWithDebInfo bash tools/build.sh build-asan -DDEPTRACK_SANITIZE=ON \
    -DDEPTRACK_UNITY=ON -DDEPTRACK_BUILD_BENCH=OFF "${lines_only[@]}"
  echo "== tests under ASan+UBSan"
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    ctest --test-dir build-asan --output-on-failure -j"$(nproc)"
fi
echo "== all tests passed"
