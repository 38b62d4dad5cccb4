#!/usr/bin/env bash
# Installs every build and test dependency of deptrack from Debian's archive.
# Idempotent: packages already installed are left alone, and apt is only
# contacted when something is missing. Needs root (or sudo).
set -euo pipefail

packages=(
  # toolchain
  build-essential cmake ninja-build pkg-config clang-format
  # libraries the code links against
  libopencv-dev libeigen3-dev libceres-dev libgeographiclib-dev
  libspdlog-dev libfmt-dev libcurl4-openssl-dev libv4l-dev
  libtomlplusplus-dev libcli11-dev libreaderwriterqueue-dev
  libzip-dev libsqlite3-dev libsystemd-dev libssl-dev nlohmann-json3-dev
  libcpp-httplib-dev prometheus-cpp-dev
  libavformat-dev libavcodec-dev libavutil-dev libswscale-dev
  # the report's plots (PLplot, its cairo PNG/SVG devices)
  libplplot-dev plplot-driver-cairo
  # tests and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev
  # video encode/decode for simulation and replay; ffmpeg is also the tests'
  # HTTP MJPEG camera
  ffmpeg
  # the tests' RTSP camera: GStreamer's RTSP server through python3-gi
  python3-gi gir1.2-gstreamer-1.0 gir1.2-gst-rtsp-server-1.0
  gstreamer1.0-plugins-base gstreamer1.0-plugins-good gstreamer1.0-plugins-ugly
  # the outbox's tests: real FTP/FTPS (vsftpd, its login checked by PAM's
  # pam_userdb against a Berkeley DB that perl's DB_File writes) and SFTP
  # (OpenSSH's sshd) servers, keys and certificates made by the tests
  vsftpd openssh-server openssh-client openssl perl libpam-modules curl
  # the departure archive: libpq to build against; PostgreSQL 15 with PostGIS
  # for archive_test's real central catalogue
  postgresql postgresql-15-postgis-3 libpq-dev
  time
  # the report's test opens the HTML page in headless Chromium
  chromium
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} packages present"
  exit 0
fi

echo "setup: installing ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
