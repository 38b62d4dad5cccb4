// The outbox on loopback against real servers (vsftpd for FTP and FTPS,
// sshd for SFTP): zipping and uploading ten departures of the size the
// service records (tracks as CSV text, 30 side-camera JPEGs), with its CPU
// time and the bytes it wrote to disk, beside `curl -T` of the same archive
// to the same server.
//
//   build/bench/outbox_throughput [departures=10] [repeats=3]
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <sys/resource.h>
#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "deptrack/outbox/outbox.hpp"
#include "servers/file_servers.hpp"

namespace fs = std::filesystem;
using namespace deptrack;

namespace {

double CpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

// Bytes this process has caused to be written to storage (/proc/self/io).
long long WriteBytes() {
  std::ifstream io("/proc/self/io");
  std::string key;
  long long v = 0;
  while (io >> key >> v)
    if (key == "write_bytes:") return v;
  return -1;
}

// A departure as the service writes one: 2-D and 3-D tracks as CSV text
// (about 12 s at 30 fps), 30 side-camera JPEG-sized incompressible files.
void MakeDeparture(const std::string& dir, int n, std::mt19937& rng) {
  fs::create_directories(dir);
  std::normal_distribution<double> noise(0, 1);
  for (const char* name :
       {"master_track2d.csv", "remote_track2d.csv", "points.csv", "filtered.csv", "smoothed.csv"}) {
    std::ofstream f(dir + "/" + name);
    f << "utc,x,y,z,sx,sy,sz\n";
    for (int i = 0; i < 360; ++i)
      f << fmt::format("2026-12-20T10:{:02d}:{:06.3f}Z,{:.3f},{:.3f},{:.3f},{:.3f},{:.3f},{:.3f}\n",
                       n % 60, i / 30.0, 100 * i + noise(rng), 3 * i + noise(rng),
                       2 * i + noise(rng), 0.4, 0.4, 0.6);
  }
  std::uniform_int_distribution<int> byte(0, 255);
  for (int i = 0; i < 30; ++i) {
    std::string jpeg(45000, '\0');
    for (auto& c : jpeg) c = static_cast<char>(byte(rng));
    std::ofstream(dir + fmt::format("/side_{:02d}.jpg", i), std::ios::binary) << jpeg;
  }
  std::ofstream(dir + "/departure.json")
      << "{\"format\": \"deptrack-departure/1\", \"files\": []}\n";
}

struct Run {
  double seconds = 0, cpu = 0;
  long long written = 0;
  std::int64_t archive_bytes = 0;
};

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  const int departures = argc > 1 ? std::atoi(argv[1]) : 10;
  const int repeats = argc > 2 ? std::atoi(argv[2]) : 3;
  spdlog::set_level(spdlog::level::err);  // the offline zipping step warns by design
  const fs::path work = fs::temp_directory_path() / fmt::format("outbox-bench-{}", ::getpid());
  fs::create_directories(work);
  testing::FtpServerOptions fo;
  fo.password = "bench-password";
  testing::VsftpdServer ftp(work.string(), fo);
  fo.tls = true;
  fo.tls13 = false;
  testing::VsftpdServer ftps(work.string(), fo);
  testing::SshdServer sftp(work.string());
  const std::string creds_ftp = (work / "ftp.credentials").string();
  std::ofstream(creds_ftp) << "user = \"deptrack\"\npassword = \"bench-password\"\n";
  ::chmod(creds_ftp.c_str(), 0600);
  const std::string creds_sftp = (work / "sftp.credentials").string();
  std::ofstream(creds_sftp) << fmt::format(
      "user = \"{}\"\nprivate_key = \"{}\"\npublic_key = \"{}\"\n", sftp.user(), sftp.private_key(),
      sftp.public_key());
  ::chmod(creds_sftp.c_str(), 0600);

  fmt::print("outbox on loopback: {} departures an archive, median of {} runs\n\n", departures,
             repeats);
  fmt::print(
      "| server | archive MB | zip s | upload s | outbox MB/s | curl -T MB/s | CPU s / departure | "
      "disk MB written / departure |\n|---|---|---|---|---|---|---|---|\n");
  std::mt19937 rng(7);
  for (const char* scheme : {"ftp", "ftps", "sftp"}) {
    std::vector<double> zip_s, up_s, curl_s, cpu, written;
    std::int64_t archive_bytes = 0;
    for (int r = 0; r < repeats; ++r) {
      const fs::path box = work / fmt::format("{}-{}", scheme, r);
      outbox::OutboxOptions o;
      o.departures_dir = (box / "departures").string();
      o.dir = (box / "outbox").string();
      o.box = "bench";
      o.batch_departures = departures;
      o.min_free_bytes = 0;
      auto& s = o.server;
      if (std::string(scheme) == "sftp") {
        s.url = sftp.url();
        s.scheme = outbox::Scheme::kSftp;
        s.host_key_sha256 = sftp.host_key_sha256();
        s.credentials_file = creds_sftp;
      } else if (std::string(scheme) == "ftps") {
        s.url = fmt::format("ftps://127.0.0.1:{}/", ftps.port());
        s.scheme = outbox::Scheme::kFtps;
        s.ca_file = ftps.ca_file();
        s.credentials_file = creds_ftp;
      } else {
        s.url = ftp.url();
        s.scheme = outbox::Scheme::kFtp;
        s.allow_plain_ftp = true;
        s.credentials_file = creds_ftp;
      }
      for (int d = 0; d < departures; ++d)
        MakeDeparture(o.departures_dir + fmt::format("/20261220T10{:02d}00.000Z-{:03d}", d, d + 1),
                      d, rng);
      ::sync();
      const auto creds = outbox::ReadCredentials(s.credentials_file);
      // Zipping first, with the server out of reach (port 1 refuses at once).
      double zip_seconds = 0, zip_cpu = 0;
      long long zip_written = 0;
      {
        outbox::OutboxOptions offline = o;
        offline.server.url =
            s.scheme == outbox::Scheme::kSftp ? "sftp://127.0.0.1:1/x/" : "ftps://127.0.0.1:1/";
        outbox::Outbox zipper(offline, creds);
        zipper.Scan();
        const double c0 = CpuSeconds();
        const long long w0 = WriteBytes();
        const auto t0 = std::chrono::steady_clock::now();
        zipper.Step(true);
        zip_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        zip_cpu = CpuSeconds() - c0;
        zip_written = WriteBytes() - w0;
      }
      outbox::Outbox out(o, creds);
      const double c0 = CpuSeconds();
      const long long w0 = WriteBytes();
      const auto t0 = std::chrono::steady_clock::now();
      const int confirmed = out.Step(true);
      const auto t1 = std::chrono::steady_clock::now();
      const double c1 = CpuSeconds();
      const long long w1 = WriteBytes();
      if (confirmed != 1) {
        fmt::print(stderr, "{}: upload failed: {}\n", scheme, out.Status().dump(2));
        return 1;
      }
      const auto a = out.Archives().at(0);
      archive_bytes = a.bytes;
      const double upload = std::chrono::duration<double>(t1 - t0).count();
      // The archive as the server holds it, sent again by curl's own client.
      const std::string remote_root = std::string(scheme) == "sftp"   ? sftp.root()
                                      : std::string(scheme) == "ftps" ? ftps.root()
                                                                      : ftp.root();
      const std::string copy = (box / "copy.zip").string();
      fs::copy_file(remote_root + "/" + a.name, copy);
      std::string cmd;
      if (std::string(scheme) == "sftp")
        cmd = fmt::format(
            "curl -sS -T {} --key {} --pubkey {} --hostpubsha256 {} {}curl-{}.zip", copy,
            sftp.private_key(), sftp.public_key(), sftp.host_key_sha256(),
            fmt::format("sftp://{}@127.0.0.1:{}{}/", sftp.user(), sftp.port(), sftp.root()), r);
      else
        cmd = fmt::format(
            "curl -sS -T {} {} --user deptrack:bench-password {}curl-{}.zip", copy,
            std::string(scheme) == "ftps" ? "--ssl-reqd --tls-max 1.2 --cacert " + ftps.ca_file()
                                          : "",
            std::string(scheme) == "ftps" ? fmt::format("ftp://127.0.0.1:{}/", ftps.port())
                                          : ftp.url(),
            r);
      const auto t2 = std::chrono::steady_clock::now();
      if (std::system(cmd.c_str()) != 0) {
        fmt::print(stderr, "{}: curl failed\n", scheme);
        return 1;
      }
      const auto t3 = std::chrono::steady_clock::now();
      curl_s.push_back(std::chrono::duration<double>(t3 - t2).count());
      up_s.push_back(upload);
      zip_s.push_back(zip_seconds);
      cpu.push_back((zip_cpu + c1 - c0) / departures);
      written.push_back(static_cast<double>(zip_written + w1 - w0) / 1e6 / departures);
    }
    const double mb = static_cast<double>(archive_bytes) / 1e6;
    fmt::print("| {} | {:.1f} | {:.2f} | {:.2f} | {:.0f} | {:.0f} | {:.3f} | {:.2f} |\n", scheme,
               mb, Median(zip_s), Median(up_s), mb / Median(up_s), mb / Median(curl_s), Median(cpu),
               Median(written));
  }
  fmt::print(
      "\nzip: building the archive (hashing, deflating text, reading it back, fsync); "
      "upload: the outbox's whole upload (size probe, .part, size check, rename, size check, "
      "checksum file placed and read back); curl -T: one plain upload of the same file. CPU "
      "and disk writes: this process, zip and upload, per departure.\n");
  std::error_code ec;
  fs::remove_all(work, ec);
  return 0;
}
