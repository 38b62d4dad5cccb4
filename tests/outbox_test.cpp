// The outbox against real servers on loopback (vsftpd for FTP and FTPS,
// OpenSSH's sshd for SFTP), and through its faults: a server frozen, killed,
// refusing the login, out of disk; a transfer cut off; the uplink down for
// a simulated day; the box killed or its power cut at random points.
#include "deptrack/outbox/outbox.hpp"

#include <gtest/gtest.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <zip.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include "deptrack/core/error.hpp"
#include "deptrack/core/hash.hpp"
#include "deptrack/core/time.hpp"
#include "powercut/image.hpp"
#include "servers/file_servers.hpp"
#include "support/process.hpp"
#include "support/support.hpp"

namespace deptrack::outbox {
namespace {

namespace fs = std::filesystem;
using deptrack::testing::ChildProcess;
using deptrack::testing::ReadFile;
using deptrack::testing::TempDir;

constexpr const char* kPassword = "Pw-9f3kQz7-never-in-logs";
// The server's folder the box uploads to (made by the first upload).
constexpr const char* kFolder = "incoming/deptrack";

std::string RandomBytes(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::string s(n, '\0');
  for (auto& c : s) c = static_cast<char>(rng() & 0xff);
  return s;
}

// A departure folder as the recorder writes one: tracks, side JPEGs and a
// departure.json that lists every other file with its hash.
std::string MakeDeparture(const std::string& root, int number, int side_jpegs = 3,
                          std::size_t track_bytes = 20000) {
  const std::string name = fmt::format("20261220T{:06d}.000Z-{:03d}", 100000 + number, number);
  const std::string dir = root + "/" + name;
  fs::create_directories(dir);
  std::vector<std::pair<std::string, std::string>> files = {
      {"smoothed.csv", RandomBytes(track_bytes, static_cast<unsigned>(number))},
      {"points.csv", RandomBytes(track_bytes / 2, static_cast<unsigned>(number + 1000))}};
  for (int i = 0; i < side_jpegs; ++i)
    files.push_back({fmt::format("side_{:02d}.jpg", i),
                     RandomBytes(30000, static_cast<unsigned>(number * 100 + i))});
  nlohmann::json j;
  j["format"] = "deptrack-departure/1";
  j["number"] = number;
  for (const auto& [f, content] : files) {
    std::ofstream(dir + "/" + f, std::ios::binary) << content;
    j["files"].push_back(
        {{"name", f}, {"bytes", content.size()}, {"sha256", hash::Sha256Hex(content)}});
  }
  std::ofstream(dir + "/departure.json") << j.dump(2);
  return dir;
}

// What a zip holds: entry name → bytes.
std::map<std::string, std::string> ZipEntries(const std::string& path) {
  std::map<std::string, std::string> out;
  int err = 0;
  zip_t* za = zip_open(path.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &err);
  if (za == nullptr) {
    ADD_FAILURE() << path << ": does not open as a zip (" << err << ")";
    return out;
  }
  for (zip_int64_t i = 0; i < zip_get_num_entries(za, 0); ++i) {
    zip_stat_t st;
    zip_stat_index(za, static_cast<zip_uint64_t>(i), 0, &st);
    std::string data(st.size, '\0');
    zip_file_t* f = zip_fopen_index(za, static_cast<zip_uint64_t>(i), 0);
    EXPECT_EQ(zip_fread(f, data.data(), st.size), static_cast<zip_int64_t>(st.size));
    zip_fclose(f);
    out[st.name] = data;
  }
  zip_discard(za);
  return out;
}

// Every archive on the server: complete, its name's and its .sha256's hash
// its own, and every departure of `departures` in exactly one of them with
// each file byte-identical to the local one (read before any deletion).
void ExpectServerHoldsEachOnce(
    const std::string& server_root,
    const std::map<std::string, std::map<std::string, std::string>>& departures) {
  std::map<std::string, int> seen;
  int archives = 0;
  for (const auto& e : fs::directory_iterator(server_root)) {
    const std::string name = e.path().filename().string();
    EXPECT_EQ(name.find(".part"), std::string::npos) << "left on the server: " << name;
    if (e.path().extension() != ".zip") continue;
    ++archives;
    const std::string bytes = ReadFile(e.path().string());
    const std::string sha = hash::Sha256Hex(bytes);
    EXPECT_NE(name.find(sha.substr(0, 16)), std::string::npos)
        << name << " is not what its name says";
    EXPECT_EQ(ReadFile(e.path().string() + ".sha256"), sha + "  " + name + "\n");
    const auto entries = ZipEntries(e.path().string());
    ASSERT_TRUE(entries.count("manifest.json")) << name;
    const auto manifest = nlohmann::json::parse(entries.at("manifest.json"));
    for (const auto& d : manifest["departures"]) {
      const std::string dn = d["name"];
      ++seen[dn];
      ASSERT_TRUE(departures.count(dn)) << dn << " is not one of the departures";
      for (const auto& [file, content] : departures.at(dn)) {
        const auto it = entries.find(dn + "/" + file);
        ASSERT_NE(it, entries.end()) << dn << "/" << file << " missing from " << name;
        EXPECT_TRUE(it->second == content) << dn << "/" << file << " differs in " << name;
      }
    }
  }
  for (const auto& [dn, files] : departures)
    EXPECT_EQ(seen[dn], 1) << dn << " reached the server " << seen[dn] << " times";
  EXPECT_GT(archives, 0);
}

std::map<std::string, std::string> FolderContents(const std::string& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::directory_iterator(dir))
    out[e.path().filename().string()] = ReadFile(e.path().string());
  return out;
}

// The FTPS server most fault tests use, with the box's password.
deptrack::testing::FtpServerOptions Ftps() {
  deptrack::testing::FtpServerOptions o;
  o.tls = true;
  o.password = kPassword;
  return o;
}

// A deptrack command's exit code and output (stdout and stderr).
std::pair<int, std::string> Deptrack(const std::string& args) {
  const std::string cmd = std::string(DEPTRACK_BINARY) + " " + args + " 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  std::string out;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  const int status = ::pclose(p);
  return {WEXITSTATUS(status), out};
}

// A box: departures/, outbox/, a credentials file, and options for one of
// the servers.
struct Box {
  TempDir dir;
  std::string departures = (dir.path() / "data/departures").string();
  std::map<std::string, std::map<std::string, std::string>> recorded;
  OutboxOptions options;
  Credentials credentials;
  std::string credentials_file = (dir.path() / "credentials.toml").string();

  Box() {
    fs::create_directories(departures);
    options.departures_dir = departures;
    options.dir = (dir.path() / "data/outbox").string();
    options.box = "testbox";
    options.batch_departures = 3;
    options.min_free_bytes = 0;
    options.backoff_initial_s = 0.2;
    options.backoff_max_s = 0.5;
    options.server.connect_timeout_s = 3;
    options.server.low_speed_time_s = 3;
    options.server.attempt_timeout_s = 15;
    options.server.credentials_file = credentials_file;
  }
  void UseFtp(const deptrack::testing::VsftpdServer& s, bool tls) {
    options.server.url =
        (tls ? "ftps://127.0.0.1:" + std::to_string(s.port()) + "/" : s.url()) + kFolder + "/";
    options.server.scheme = tls ? Scheme::kFtps : Scheme::kFtp;
    options.server.allow_plain_ftp = !tls;
    if (tls) options.server.ca_file = s.ca_file();
    credentials.user = "deptrack";
    credentials.password = kPassword;
    WriteCredentials(fmt::format("user = \"deptrack\"\npassword = \"{}\"\n", kPassword));
  }
  void UseSftp(const deptrack::testing::SshdServer& s) {
    options.server.url = s.url() + kFolder + "/";
    options.server.scheme = Scheme::kSftp;
    options.server.host_key_sha256 = s.host_key_sha256();
    credentials.user = s.user();
    credentials.private_key = s.private_key();
    credentials.public_key = s.public_key();
    WriteCredentials(fmt::format("user = \"{}\"\nprivate_key = \"{}\"\npublic_key = \"{}\"\n",
                                 s.user(), s.private_key(), s.public_key()));
  }
  void WriteCredentials(const std::string& text) {
    std::ofstream(credentials_file) << text;
    ::chmod(credentials_file.c_str(), 0600);
  }
  std::string Record(int number, int side_jpegs = 3, std::size_t track_bytes = 20000) {
    const std::string folder = MakeDeparture(departures, number, side_jpegs, track_bytes);
    recorded[fs::path(folder).filename().string()] = FolderContents(folder);
    return folder;
  }
  // The configuration file `deptrack outbox` reads.
  std::string ConfigFile() const {
    const std::string path = (dir.path() / "outbox.toml").string();
    std::ofstream f(path);
    const auto& s = options.server;
    f << "[outbox]\n"
      << fmt::format("url = \"{}\"\ncredentials = \"{}\"\nbox = \"{}\"\n", s.url,
                     s.credentials_file, options.box)
      << fmt::format("departures = \"{}\"\ndir = \"{}\"\n", options.departures_dir, options.dir)
      << fmt::format("batch_departures = {}\nmin_free_mib = 0\n", options.batch_departures)
      << fmt::format("connect_timeout_s = 3\nlow_speed_time_s = 3\nattempt_timeout_s = 15\n");
    if (s.allow_plain_ftp) f << "allow_plain_ftp = true\n";
    if (!s.ca_file.empty()) f << fmt::format("ca_file = \"{}\"\n", s.ca_file);
    if (!s.host_key_sha256.empty())
      f << fmt::format("host_key_sha256 = \"{}\"\n", s.host_key_sha256);
    return path;
  }
};

// Everything the library logs during a test, to check no credential is in it.
struct LogCapture {
  std::ostringstream text;
  std::shared_ptr<spdlog::logger> previous = spdlog::default_logger();
  LogCapture() {
    auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(text);
    spdlog::set_default_logger(std::make_shared<spdlog::logger>("capture", sink));
  }
  ~LogCapture() { spdlog::set_default_logger(previous); }
};

// ---------------------------------------------------------------- options

TEST(OutboxOptions, RedactsCredentialsInUrls) {
  EXPECT_EQ(RedactUrl("ftps://user:secret@host:21/dir/"), "ftps://user:***@host:21/dir/");
  EXPECT_EQ(RedactUrl("sftp://host/dir/a@b"), "sftp://host/dir/a@b");
  EXPECT_EQ(RedactUrl("ftp://host/"), "ftp://host/");
}

// CheckOptions' ConfigError message for these options; "" when it accepts them.
std::string RefusalOf(const OutboxOptions& options) {
  try {
    CheckOptions(options);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(OutboxOptions, RefusesPlainFtpUnchosenAndUnpinnedSftp) {
  Box box;
  const auto refused = [&](const std::string& url, Scheme scheme) {
    box.options.server.url = url;
    box.options.server.scheme = scheme;
    return RefusalOf(box.options);
  };
  std::string why = refused("ftp://127.0.0.1:21/", Scheme::kFtp);
  ASSERT_FALSE(why.empty()) << "plain FTP accepted without allow_plain_ftp";
  EXPECT_NE(why.find("allow_plain_ftp"), std::string::npos) << why;
  why = refused("sftp://127.0.0.1:22/up/", Scheme::kSftp);
  ASSERT_FALSE(why.empty()) << "SFTP accepted without a pinned host key";
  EXPECT_NE(why.find("host_key_sha256"), std::string::npos) << why;
  why = refused("ftps://user:pw@127.0.0.1/", Scheme::kFtps);
  ASSERT_FALSE(why.empty()) << "a URL with credentials accepted";
  EXPECT_EQ(why.find("pw"), std::string::npos) << why;
}

TEST(OutboxOptions, CredentialsFileMustBeTheServicesAlone) {
  TempDir dir;
  const std::string path =
      dir.Write("c.toml", fmt::format("user = \"u\"\npassword = \"{}\"\n", kPassword));
  ::chmod(path.c_str(), 0644);
  try {
    ReadCredentials(path);
    FAIL() << "a world-readable credentials file accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("0644"), std::string::npos) << e.what();
  }
  ::chmod(path.c_str(), 0600);
  EXPECT_EQ(ReadCredentials(path).password, kPassword);
  EXPECT_THROW(ReadCredentials(dir.path().string() + "/missing.toml"), ConfigError);
  // A syntax error's message does not quote the line with the password.
  const std::string bad =
      dir.Write("bad.toml", fmt::format("user = \"u\"\npassword = \"{}\n", kPassword));
  ::chmod(bad.c_str(), 0600);
  try {
    ReadCredentials(bad);
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()).find(kPassword), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("line"), std::string::npos) << e.what();
  }
}

TEST(OutboxOptions, BadConfigurationExitsWith78NamingTheKey) {
  TempDir dir;
  const auto run = [&](const std::string& body) {
    const std::string cfg = dir.Write("o.toml", "[outbox]\n" + body);
    return Deptrack("outbox status --config " + cfg);
  };
  const std::string base =
      fmt::format("departures = \"{}\"\ndir = \"{}\"\ncredentials = \"{}/c\"\n",
                  dir.path().string(), dir.path().string() + "/o", dir.path().string());
  auto [rc, out] = run("url = \"gopher://127.0.0.1/\"\n" + base);
  EXPECT_EQ(rc, 78) << out;
  EXPECT_NE(out.find("url"), std::string::npos) << out;
  EXPECT_NE(out.find("unknown scheme"), std::string::npos) << out;
  std::tie(rc, out) = run("url = \"ftps://127.0.0.1/\"\nbatch_departures = 0\n" + base);
  EXPECT_EQ(rc, 78) << out;
  EXPECT_NE(out.find("batch_departures"), std::string::npos) << out;
  std::tie(rc, out) = run("url = \"ftps://127.0.0.1/\"\nbogus = 1\n" + base);
  EXPECT_EQ(rc, 78) << out;
  EXPECT_NE(out.find("bogus"), std::string::npos) << out;
  // flush needs the credentials: missing, then open to others.
  const std::string cfg = dir.Write("f.toml", "[outbox]\nurl = \"ftps://127.0.0.1:1/\"\n" + base);
  const auto flush = [&] { return Deptrack("outbox flush --config " + cfg); };
  std::tie(rc, out) = flush();
  EXPECT_EQ(rc, 78) << out;
  EXPECT_NE(out.find("credentials file"), std::string::npos) << out;
  const std::string c = dir.Write("c", "user = \"u\"\npassword = \"p4ss-word\"\n");
  ::chmod(c.c_str(), 0640);
  std::tie(rc, out) = flush();
  EXPECT_EQ(rc, 78) << out;
  EXPECT_NE(out.find("chmod 600"), std::string::npos) << out;
  EXPECT_EQ(out.find("p4ss-word"), std::string::npos) << out;
}

// ---------------------------------------------------------------- archives

TEST(OutboxArchive, ZipsBatchesWithAManifestAndChecksEachDeparture) {
  Box box;
  box.options.server.url = "ftps://127.0.0.1:1/";  // never reached: only zipping here
  box.options.batch_departures = 3;
  box.WriteCredentials("user = \"u\"\npassword = \"p\"\n");
  for (int i = 1; i <= 7; ++i) box.Record(i);
  // A departure whose file no longer matches its record is still sent, and marked.
  std::ofstream(box.departures + "/20261220T100007.000Z-007/points.csv", std::ios::app) << "x";
  Outbox out(box.options, ReadCredentials(box.credentials_file));
  EXPECT_EQ(out.Scan(), 7);
  EXPECT_EQ(out.Scan(), 0);  // idempotent
  out.Step(false);
  const auto archives = out.Archives();
  ASSERT_EQ(archives.size(), 2u);  // 3 + 3; the 7th waits for its batch
  for (const auto& a : archives) {
    EXPECT_EQ(a.state, "ready");
    EXPECT_EQ(a.departures, 3);
    const std::string path = box.options.dir + "/archives/" + a.name;
    EXPECT_EQ(hash::Sha256Hex(ReadFile(path)), a.sha256);
    EXPECT_NE(a.name.find(a.sha256.substr(0, 16)), std::string::npos);
    const auto entries = ZipEntries(path);
    const auto manifest = nlohmann::json::parse(entries.at("manifest.json"));
    EXPECT_EQ(manifest["format"], "deptrack-archive/1");
    EXPECT_EQ(manifest["box"], "testbox");
    for (const auto& d : manifest["departures"]) {
      EXPECT_EQ(d["check"], "ok") << d.dump();
      for (const auto& f : d["files"]) {
        const std::string entry = d["name"].get<std::string>() + "/" + f["name"].get<std::string>();
        EXPECT_EQ(hash::Sha256Hex(entries.at(entry)), f["sha256"]) << entry;
        EXPECT_EQ(static_cast<std::int64_t>(entries.at(entry).size()),
                  f["bytes"].get<std::int64_t>());
      }
    }
  }
  const auto status = out.Status();
  EXPECT_EQ(status["backlog"]["departures_pending"], 1);
  EXPECT_EQ(status["backlog"]["archives_ready"], 2);
  // force: the last one goes on its own, marked as not matching its record.
  out.Step(true);
  const auto all = out.Archives();
  ASSERT_EQ(all.size(), 3u);
  const auto last = ZipEntries(box.options.dir + "/archives/" + all.back().name);
  const auto manifest = nlohmann::json::parse(last.at("manifest.json"));
  EXPECT_NE(manifest["departures"][0]["check"].get<std::string>().find("points.csv"),
            std::string::npos);
}

// ---------------------------------------------------------------- servers

enum class Proto { kFtp, kFtps, kSftp };
std::string ProtoName(const ::testing::TestParamInfo<Proto>& p) {
  return p.param == Proto::kFtp ? "Ftp" : p.param == Proto::kFtps ? "Ftps" : "Sftp";
}

// One of the three servers, and a box pointed at it.
struct Rig {
  explicit Rig(Proto p) : proto(p) {
    if (p == Proto::kSftp) {
      sshd = std::make_unique<deptrack::testing::SshdServer>(work.path().string());
      box.UseSftp(*sshd);
    } else {
      deptrack::testing::FtpServerOptions o;
      o.tls = p == Proto::kFtps;
      o.password = kPassword;
      ftp = std::make_unique<deptrack::testing::VsftpdServer>(work.path().string(), o);
      box.UseFtp(*ftp, o.tls);
    }
  }
  std::string root() const { return (sshd ? sshd->root() : ftp->root()) + "/" + kFolder; }
  void Stop() { sshd ? sshd->Stop() : ftp->Stop(); }
  void Continue() { sshd ? sshd->Continue() : ftp->Continue(); }
  void Kill() { sshd ? sshd->Kill() : ftp->Kill(); }
  void Start() { sshd ? sshd->Start() : ftp->Start(); }
  void KillSessions() { sshd ? sshd->KillSessions() : ftp->KillSessions(); }
  std::int64_t PartBytes() const {
    std::int64_t n = 0;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(root(), ec))
      if (e.path().extension() == ".part") n += static_cast<std::int64_t>(e.file_size(ec));
    return n;
  }

  Proto proto;
  TempDir work;
  std::unique_ptr<deptrack::testing::VsftpdServer> ftp;
  std::unique_ptr<deptrack::testing::SshdServer> sshd;
  Box box;
};

class OutboxServer : public ::testing::TestWithParam<Proto> {};

TEST_P(OutboxServer, UploadsEveryDepartureOnceAndConfirmsIt) {
  LogCapture log;
  Rig rig(GetParam());
  for (int i = 1; i <= 7; ++i) rig.box.Record(i);
  {
    Outbox out(rig.box.options, rig.box.credentials);
    out.Scan();
    EXPECT_EQ(out.Step(false), 2) << out.Status().dump(2);  // two full batches
    EXPECT_EQ(out.Step(true), 1);                           // flush: the last departure alone
    EXPECT_EQ(out.Step(true), 0);                           // nothing more
    for (const auto& a : out.Archives()) {
      EXPECT_EQ(a.state, "confirmed") << a.name << ": " << a.last_error;
      EXPECT_FALSE(
          fs::exists(rig.box.options.dir + "/archives/" + a.name));  // the local copy is done with
    }
    const auto status = out.Status();
    EXPECT_EQ(status["backlog"]["archives_ready"], 0);
    EXPECT_EQ(status["uploaded"]["departures"], 7);
    EXPECT_TRUE(status["last_success_utc"].is_string());
    // No room was needed: every departure is still on the box.
    for (const auto& [name, files] : rig.box.recorded)
      EXPECT_TRUE(fs::exists(rig.box.departures + "/" + name));
  }
  ExpectServerHoldsEachOnce(rig.root(), rig.box.recorded);
  EXPECT_EQ(log.text.str().find(kPassword), std::string::npos);
}

TEST_P(OutboxServer, AFrozenServerCostsOneAttemptItsDeadlineThenItGoesOn) {
  Rig rig(GetParam());
  rig.box.options.batch_departures = 1;
  rig.box.options.server.low_speed_time_s = 2;
  rig.box.options.server.attempt_timeout_s = 60;
  rig.box.options.server.max_send_bytes_per_s = 2 << 20;  // 4.5 MiB take 2 s: frozen in the middle
  rig.box.Record(1, 0, 3u << 20);
  Outbox out(rig.box.options, rig.box.credentials);
  out.Scan();
  std::thread freezer([&] {
    for (int i = 0; i < 4000 && rig.PartBytes() < (1 << 20); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    rig.Stop();
  });
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(out.Step(true), 0);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  freezer.join();
  // Abandoned by its low-speed deadline, not left hanging on the frozen server.
  EXPECT_LT(took, 30.0);
  auto a = out.Archives();
  ASSERT_EQ(a.size(), 1u);
  EXPECT_EQ(a[0].state, "ready");
  EXPECT_FALSE(a[0].last_error.empty());
  rig.Continue();
  // The server's session of the abandoned transfer may still hold the
  // file for a moment (vsftpd locks uploads): retried as backoff would.
  int confirmed = 0;
  for (int i = 0; i < 10 && confirmed == 0; ++i) {
    confirmed = out.Step(true);
    if (confirmed == 0) std::this_thread::sleep_for(std::chrono::seconds(1));
  }
  EXPECT_EQ(confirmed, 1) << out.Archives()[0].last_error << "\n"
                          << (rig.ftp ? rig.ftp->LogTail() : rig.sshd->LogTail());
  ExpectServerHoldsEachOnce(rig.root(), rig.box.recorded);
}

TEST_P(OutboxServer, StoppingAbandonsAnUploadInProgressAtOnce) {
  Rig rig(GetParam());
  rig.box.options.batch_departures = 1;
  rig.box.options.server.max_send_bytes_per_s = 1 << 20;  // 4.5 MiB: 4 s
  rig.box.Record(1, 0, 3u << 20);
  {
    Outbox out(rig.box.options, rig.box.credentials);
    out.Scan();
    out.Start();  // the service's worker
    for (int i = 0; i < 4000 && rig.PartBytes() < (1 << 19); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    const auto t0 = std::chrono::steady_clock::now();
    out.Stop();
    const double took =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_LT(took, 2.5);
    const auto a = out.Archives();
    ASSERT_EQ(a.size(), 1u);
    EXPECT_EQ(a[0].state, "ready");
    EXPECT_NE(a[0].last_error.find("abandoned"), std::string::npos) << a[0].last_error;
  }
  // The next start goes on with it.
  Outbox out(rig.box.options, rig.box.credentials);
  out.Start();
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  for (int i = 0; i < 300 && out.Archives()[0].state != "confirmed"; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  out.Stop();
  EXPECT_EQ(out.Archives()[0].state, "confirmed") << out.Archives()[0].last_error;
  ExpectServerHoldsEachOnce(rig.root(), rig.box.recorded);
}

TEST_P(OutboxServer, ServerKilledMidUploadThenRestarted) {
  Rig rig(GetParam());
  rig.box.options.batch_departures = 1;
  rig.box.options.server.max_send_bytes_per_s = 4 << 20;
  for (int i = 1; i <= 3; ++i) rig.box.Record(i, 3, 3u << 20);
  Outbox out(rig.box.options, rig.box.credentials);
  out.Scan();
  std::thread killer([&] {
    for (int i = 0; i < 4000 && rig.PartBytes() < (1 << 20); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    rig.KillSessions();  // the transfer cut off: a truncated .part stays on the server
    rig.Kill();
  });
  EXPECT_EQ(out.Step(true), 0);
  killer.join();
  EXPECT_EQ(out.Step(true), 0);  // down: refused at once
  EXPECT_FALSE(out.Status()["last_error"].is_null());
  rig.Start();
  EXPECT_EQ(out.Step(true), 3) << out.Status().dump(2);
  ExpectServerHoldsEachOnce(rig.root(), rig.box.recorded);
}

TEST_P(OutboxServer, ATransferCutOffIsNeverTakenForComplete) {
  Rig rig(GetParam());
  rig.box.options.batch_departures = 1;
  rig.box.options.server.max_send_bytes_per_s = 4 << 20;
  rig.box.Record(1, 3, 3u << 20);
  Outbox out(rig.box.options, rig.box.credentials);
  out.Scan();
  std::thread cutter([&] {
    for (int i = 0; i < 4000 && rig.PartBytes() < (1 << 20); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    rig.KillSessions();
  });
  EXPECT_EQ(out.Step(true), 0);
  cutter.join();
  for (const auto& e : fs::directory_iterator(rig.root()))
    EXPECT_EQ(e.path().extension(), ".part") << "only the cut-off part may be there: " << e.path();
  EXPECT_EQ(out.Step(true), 1) << out.Status().dump(2);
  ExpectServerHoldsEachOnce(rig.root(), rig.box.recorded);
}

INSTANTIATE_TEST_SUITE_P(Servers, OutboxServer,
                         ::testing::Values(Proto::kFtp, Proto::kFtps, Proto::kSftp), ProtoName);

TEST(OutboxFaults, ARefusedLoginKeepsEverythingAndNeverShowsThePassword) {
  LogCapture log;
  TempDir work;
  auto o = Ftps();
  o.refuse_login = true;
  deptrack::testing::VsftpdServer server(work.path().string(), o);
  Box box;
  box.UseFtp(server, true);
  box.Record(1);
  Outbox out(box.options, box.credentials);
  out.Scan();
  EXPECT_EQ(out.Step(true), 0);
  const auto status = out.Status();
  const std::string error = status["last_error"].get<std::string>();
  EXPECT_NE(error.find("530"), std::string::npos) << error;
  EXPECT_EQ(status.dump().find(kPassword), std::string::npos);
  EXPECT_EQ(log.text.str().find(kPassword), std::string::npos) << log.text.str();
  EXPECT_TRUE(fs::exists(box.departures + "/" + box.recorded.begin()->first));
  EXPECT_EQ(out.Archives().at(0).state, "ready");
}

TEST(OutboxFaults, AServerOutOfDiskFailsTheAttemptNotTheArchive) {
  TempDir work;
  auto o = Ftps();
  o.max_file_bytes = 200000;
  auto server = std::make_unique<deptrack::testing::VsftpdServer>(work.path().string(), o);
  Box box;
  box.options.batch_departures = 1;
  box.UseFtp(*server, true);
  box.Record(1, 3, 1u << 20);
  {
    Outbox out(box.options, box.credentials);
    out.Scan();
    EXPECT_EQ(out.Step(true), 0);
    const auto a = out.Archives().at(0);
    EXPECT_EQ(a.state, "ready");
    EXPECT_FALSE(a.last_error.empty());
  }
  // Room made on the server: the same outbox state goes on against it.
  server.reset();
  o.max_file_bytes = 0;
  deptrack::testing::VsftpdServer roomy(work.path().string(), o);
  box.UseFtp(roomy, true);
  Outbox out(box.options, box.credentials);
  EXPECT_EQ(out.Step(true), 1) << out.Status().dump(2);
  ExpectServerHoldsEachOnce(roomy.root() + "/" + kFolder, box.recorded);
}

TEST(OutboxFaults, ADayLongOutageOnlyDelays) {
  TempDir work;
  auto o = Ftps();
  deptrack::testing::VsftpdServer server(work.path().string(), o);
  server.Kill();  // the uplink is down from the start
  Box box;
  box.UseFtp(server, true);
  box.options.backoff_initial_s = 10;
  box.options.backoff_max_s = 600;
  std::atomic<TimeNs> now{ParseUtc("2026-12-20T00:00:00Z")->t};
  box.options.now = [&] { return now.load(); };
  Outbox out(box.options, box.credentials);
  int recorded = 0;
  for (int minute = 5; minute <= 24 * 60; minute += 5) {
    now += 5 * 60 * kNsPerSecond;
    if (minute % 30 == 0) out.Add(box.Record(++recorded));
    EXPECT_EQ(out.Step(false), 0);
  }
  int attempts = 0;
  for (const auto& a : out.Archives()) {
    EXPECT_EQ(a.state, "ready");
    attempts += a.attempts;
  }
  EXPECT_EQ(out.Archives().size(), 16u);  // 48 departures in batches of 3, all kept
  // It kept trying all day, backing off to about every 10 minutes (a step
  // every 5 simulated minutes): neither given up nor hammering.
  EXPECT_GT(attempts, 24 * 60 / 15);
  EXPECT_LT(attempts, 24 * 60 / 5);
  server.Start();
  now += 15 * 60 * kNsPerSecond;  // past any backoff
  EXPECT_EQ(out.Step(false), 16) << out.Status().dump(2);
  ExpectServerHoldsEachOnce(server.root() + "/" + kFolder, box.recorded);
}

TEST(OutboxFaults, OverQuotaTheSideJpegsGoFirstAndTrackDataStay) {
  Box box;
  box.options.server.url =
      "ftps://127.0.0.1:" + std::to_string(deptrack::testing::FreeTcpPort()) + "/";
  box.WriteCredentials("user = \"u\"\npassword = \"p\"\n");
  box.credentials = ReadCredentials(box.credentials_file);
  box.options.batch_departures = 3;
  for (int i = 1; i <= 5; ++i) box.Record(i);  // 3 JPEGs of 30 kB + 30 kB of tracks each
  box.options.quota_bytes = 400000;            // less than the 5 departures and their archive
  Outbox out(box.options, box.credentials);
  out.Scan();
  EXPECT_EQ(out.Step(false), 0);  // nothing reachable
  const auto status = out.Status();
  EXPECT_EQ(status["disk"]["state"], "critical") << status.dump(2);
  for (const auto& d : out.Departures()) {
    const std::string folder = box.departures + "/" + d.name;
    EXPECT_TRUE(fs::exists(folder + "/smoothed.csv")) << d.name << ": track data dropped";
    EXPECT_TRUE(fs::exists(folder + "/points.csv")) << d.name;
    if (d.state == "pending") {  // not yet zipped: its pictures made room
      EXPECT_FALSE(fs::exists(folder + "/side_00.jpg")) << d.name;
      EXPECT_GT(d.side_dropped, 0);
    } else {  // zipped and not confirmed: untouched
      EXPECT_TRUE(fs::exists(folder + "/side_00.jpg")) << d.name;
    }
  }
}

// `deptrack outbox flush` as the box runs it, in its own process; the
// environment `env` added ("NAME=value").
int RunFlush(const Box& box, const std::string& config, const std::vector<std::string>& env,
             const std::string& log) {
  std::vector<std::string> argv = {"/usr/bin/env"};
  for (const auto& e : env) argv.push_back(e);
  // Under ASan a preloaded library may come before its runtime (the
  // power-cut layer): allowed, the shim itself is not instrumented.
  if (!env.empty())
    if (const char* asan = std::getenv("ASAN_OPTIONS"))
      argv.push_back(std::string("ASAN_OPTIONS=") + asan + ":verify_asan_link_order=0");
  for (const char* a : {DEPTRACK_BINARY, "outbox", "flush", "--config"}) argv.push_back(a);
  argv.push_back(config);
  (void)box;
  ChildProcess p(argv, log);
  return p.Wait(300);
}

TEST(OutboxFaults, KilledAtAHundredRandomPointsLosesNothingAndSendsNothingTwice) {
  TempDir work;
  auto o = Ftps();
  deptrack::testing::VsftpdServer server(work.path().string(), o);
  Box box;
  box.UseFtp(server, true);
  box.options.batch_departures = 2;
  const std::string config = box.ConfigFile();
  const std::string log = (work.path() / "flush.log").string();
  std::mt19937 rng(20261220);
  std::uniform_int_distribution<int> point(1, 24);
  // A hundred runs; forty under the sanitizers (each run there is several
  // times slower), still enough to land on most of the 24 points.
#ifdef __SANITIZE_ADDRESS__
  constexpr int kRuns = 40;
#else
  constexpr int kRuns = 100;
#endif
  int killed = 0;
  for (int i = 1; i <= kRuns; ++i) {
    box.Record(i, 1, 4000);
    const int status =
        RunFlush(box, config, {fmt::format("DEPTRACK_FAULT_KILL_AT={}", point(rng))}, log);
    if (WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) ++killed;
  }
  EXPECT_GT(killed, kRuns / 2);  // the points fell inside the work
  int status = -1;
  for (int i = 0; i < 5 && status != 0; ++i) status = RunFlush(box, config, {}, log);
  EXPECT_EQ(status, 0) << ReadFile(log);
  ExpectServerHoldsEachOnce(server.root() + "/" + kFolder, box.recorded);
  EXPECT_EQ(ReadFile(log).find(kPassword), std::string::npos);
}

TEST(OutboxFaults, APowerCutAtRandomMomentsKeepsWhatFsyncPromised) {
  TempDir work;
  auto o = Ftps();
  deptrack::testing::VsftpdServer server(work.path().string(), o);
  Box box;
  box.UseFtp(server, true);
  box.options.batch_departures = 2;
  const std::string config = box.ConfigFile();
  const std::string log = (work.path() / "flush.log").string();
  const std::string root = (box.dir.path() / "data").string();
  const std::string store = (work.path() / "store").string();
  const std::string count = (work.path() / "count").string();
  std::mt19937 rng(1220);
  // The cut falls anywhere in a run: up to half as many calls again as the
  // last whole run made (the first runs' range is wide enough for one).
  std::int64_t calls = 2000;
  int cut = 0;
  for (int i = 1; i <= 30; ++i) {
    box.Record(i, 1, 4000);
    fs::remove_all(store);
    deptrack::testing::powercut::Seed(root, store);
    const auto at = std::uniform_int_distribution<std::int64_t>(1, calls)(rng);
    const auto env =
        deptrack::testing::powercut::Environment(DEPTRACK_POWERCUT_SHIM, root, store, at, count);
    const int status = RunFlush(box, config, env, log);
    if (WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) {
      ++cut;
      deptrack::testing::powercut::Rebuild(root, store);
    } else {
      calls = std::max<std::int64_t>(10, deptrack::testing::powercut::ReadCount(count) * 3 / 2);
    }
    // What is left opens and is whole (a cut before it was made leaves none).
    if (!fs::exists(root + "/outbox/outbox.sqlite")) continue;
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open_v2((root + "/outbox/outbox.sqlite").c_str(), &db, SQLITE_OPEN_READWRITE,
                              nullptr),
              SQLITE_OK);
    sqlite3_stmt* st = nullptr;
    sqlite3_prepare_v2(db, "PRAGMA integrity_check", -1, &st, nullptr);
    ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
    EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(st, 0)), "ok")
        << "after run " << i;
    sqlite3_finalize(st);
    sqlite3_close(db);
  }
  EXPECT_GT(cut, 10);
  int status = -1;
  for (int i = 0; i < 5 && status != 0; ++i) status = RunFlush(box, config, {}, log);
  EXPECT_EQ(status, 0) << ReadFile(log);
  ExpectServerHoldsEachOnce(server.root() + "/" + kFolder, box.recorded);
}

TEST(OutboxFaults, AFullLocalDiskFailsTheFlushClearlyAndLosesNothing) {
  TempDir work;
  auto o = Ftps();
  deptrack::testing::VsftpdServer server(work.path().string(), o);
  Box box;
  box.UseFtp(server, true);
  const std::string config = box.ConfigFile();
  for (int i = 1; i <= 3; ++i) box.Record(i, 3, 100000);
  const std::string log = (work.path() / "flush.log").string();
  // Writes past 300 KiB fail with EFBIG (SIGXFSZ ignored), as on a full
  // disk: room for the state, not for the archive (about 700 kB).
  ChildProcess full({"/bin/sh", "-c",
                     std::string("trap '' XFSZ; ulimit -f 300; exec ") + DEPTRACK_BINARY +
                         " outbox flush --config " + config},
                    log);
  const int status = full.Wait(120);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) != 0) << status;
  EXPECT_NE(ReadFile(log).find("writing the archive failed"), std::string::npos) << ReadFile(log);
  for (const auto& [name, files] : box.recorded)
    EXPECT_EQ(FolderContents(box.departures + "/" + name), files) << name;
  EXPECT_EQ(RunFlush(box, config, {}, log), 0) << ReadFile(log);
  ExpectServerHoldsEachOnce(server.root() + "/" + kFolder, box.recorded);
}

}  // namespace
}  // namespace deptrack::outbox
