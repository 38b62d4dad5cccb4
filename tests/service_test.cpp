// The live service: its configuration (every shipped one loads; every bad
// one is refused with the key named and exit 78; --check-config prints what
// is in effect), operating hours across daylight saving, the systemd unit
// (systemd-analyze verify and security), and the real executable running
// against two real MJPEG cameras (ffmpeg serving a rendered departure on
// loopback): the departure recorded as a folder after SIGTERM, a bad
// configuration on SIGHUP refused and the old one kept, the status file,
// and the sd_notify protocol on a socket the test listens on.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zip.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <thread>

#include "deptrack/core/error.hpp"
#include "deptrack/core/hash.hpp"
#include "deptrack/service/config.hpp"
#include "deptrack/service/health.hpp"
#include "servers/file_servers.hpp"
#include "support/clip.hpp"
#include "support/process.hpp"
#include "support/support.hpp"
// Last: it brings <resolv.h>, whose _res macro breaks Eigen's headers.
#include <httplib.h>

namespace deptrack::service {
namespace {

namespace fs = std::filesystem;
using Steady = std::chrono::steady_clock;

// Runs a shell command; its exit status and everything it printed.
std::pair<int, std::string> Shell(const std::string& cmd) {
  std::string out;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return {-1, ""};
  char buf[4096];
  while (const std::size_t n = std::fread(buf, 1, sizeof buf, p)) out.append(buf, n);
  const int status = ::pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

std::string Binary() { return DEPTRACK_BINARY; }

// `text` with every `from` replaced by `to`. (Not std::regex: GCC 12 warns
// falsely inside it under the sanitizer build, -Wmaybe-uninitialized.)
std::string ReplaceAll(std::string text, const std::string& from, const std::string& to) {
  for (auto at = text.find(from); at != std::string::npos; at = text.find(from, at + to.size()))
    text.replace(at, from.size(), to);
  return text;
}

TEST(ServiceConfig, EveryShippedServiceConfigurationLoads) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(testing::RepoPath("config"))) {
    if (e.path().extension() != ".toml") continue;
    if (testing::ReadFile(e.path().string()).find("[service]") == std::string::npos) continue;
    SCOPED_TRACE(e.path().string());
    ServiceConfig c;
    ASSERT_NO_THROW(c = LoadServiceConfig(e.path().string()));
    EXPECT_GE(c.cameras.size(), 2u);
    ++n;
  }
  EXPECT_GE(n, 1);  // config/deptrack.toml
  const ServiceConfig c = LoadServiceConfig(testing::RepoPath("config/deptrack.toml"));
  ASSERT_TRUE(c.outbox.has_value());
  EXPECT_EQ(c.outbox->server.scheme, outbox::Scheme::kFtps);
  EXPECT_EQ(c.outbox->batch_departures, 10);
  EXPECT_EQ(c.outbox->quota_bytes, 20000ll << 20);
  EXPECT_EQ(c.hours.time_zone, "America/Chicago");
  EXPECT_EQ(c.hours.start_min, 6 * 60);
  EXPECT_EQ(c.hours.end_min, 21 * 60 + 30);
  EXPECT_EQ(c.site, testing::RepoPath("config/kokc_17r.toml"));  // relative to the file
  // The computation as replay's defaults have it, but for what the file says.
  EXPECT_EQ(c.computation.max_merge_wait, std::chrono::milliseconds(200));
  EXPECT_EQ(c.computation.sigma.aircraft_type, "unknown");
  EXPECT_TRUE(c.computation.sigma.systematic);
  EXPECT_TRUE(c.computation.triangulation.apply_clock_offsets);
  EXPECT_EQ(c.effective.find("CHANGE-ME"), std::string::npos);  // the password is not shown
}

// A valid configuration with real calibration files, to break one key at
// a time.
struct Installation {
  testing::TempDir dir;
  std::string config;
  explicit Installation(const std::vector<camera::CameraCalibration>& cals,
                        const std::vector<std::string>& urls = {"http://127.0.0.1:1/a",
                                                                "http://127.0.0.1:2/b"}) {
    for (const auto& c : cals)
      camera::SaveCalibration((dir.path() / (c.name + ".toml")).string(), c);
    fs::copy_file(testing::RepoPath("config/kokc_17r.toml"), dir.path() / "site.toml");
    config = Text(urls);
    Write(config);
  }
  static std::string Text(const std::vector<std::string>& urls) {
    return "[service]\nsite = \"site.toml\"\ndata_dir = \"data\"\nstatus_interval_s = 0.2\n"
           "ready_timeout_s = 20\nhttp_port = 0\n\n[departure]\nend_after_s = "
           "3.0\n\n[[camera]]\nname = "
           "\"master\"\nurl = \"" +
           urls[0] +
           "\"\ncalibration = \"master.toml\"\nstall_after_s = 2.0\nbackoff_max_s = 1.0\n\n"
           "[[camera]]\nname = \"remote\"\nurl = \"" +
           urls[1] +
           "\"\ncalibration = \"remote.toml\"\nstall_after_s = 2.0\nbackoff_max_s = 1.0\n";
  }
  std::string Path() const { return (dir.path() / "deptrack.toml").string(); }
  void Write(const std::string& text) const { std::ofstream(Path()) << text; }
};

const testing::DepartureClip& Clip() {
  static const testing::DepartureClip clip(10.0, 0.0);  // live stamps: no camera clock offset
  return clip;
}

// Long enough that a camera lost once the departure's states are coming
// (however late a loaded machine has them: a service that cannot keep up
// drops the first frames) is lost with the departure still in view.
const testing::DepartureClip& LongClip() {
  static const testing::DepartureClip clip(20.0, 0.0);
  return clip;
}

TEST(ServiceConfig, CheckConfigPrintsEveryValueInEffect) {
  Installation inst(Clip().cals, {"rtsp://op:s3cret@127.0.0.1:1/x", "http://127.0.0.1:2/b"});
  const auto [rc, out] = Shell(Binary() + " run --check-config --config " + inst.Path());
  ASSERT_EQ(rc, 0) << out;
  for (const char* want :
       {"[tracker]", "frame_gap = 4", "[departure]", "end_after_s = 3.0", "max_length_s = 600.0",
        "[hours]", "[[camera]]", "stall_after_s = 2.0", "op:***@127.0.0.1"})
    EXPECT_NE(out.find(want), std::string::npos) << want << "\n" << out;
  EXPECT_EQ(out.find("s3cret"), std::string::npos) << out;
}

TEST(ServiceConfig, EveryBadConfigurationIsNamedAndExits78) {
  Installation inst(Clip().cals);
  const std::string good = inst.config;
  const auto replace = [&](const std::string& from, const std::string& to) {
    const auto at = good.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    std::string t = good;
    return t.replace(at, from.size(), to);
  };
  std::vector<std::pair<std::string, std::string>> cases = {
      {good + "\n[servise]\n", "unknown table 'servise'"},
      {replace("status_interval_s", "status_intervall_s"), "unknown key 'status_intervall_s'"},
      {replace("site = \"site.toml\"\n", ""), "'site'"},
      {replace("site = \"site.toml\"", "site = \"nowhere.toml\""), "nowhere.toml"},
      {replace("end_after_s = 3.0", "end_after_s = \"3\""), "end_after_s"},
      {replace("end_after_s = 3.0", "end_after_s = 3.0\nmax_length_s = 2.0"), "max_length_s"},
      {good + "\n[hours]\ntime_zone = \"Mars/Olympus\"\n", "Mars/Olympus"},
      {good + "\n[hours]\nstart = \"25:00\"\n", "'start'"},
      {good + "\n[tracker]\nframe_gapp = 3\n", "frame_gapp"},
      {good + "\n[pipeline]\nmax_merge_wait_ms = 0\n", "max_merge_wait_ms"},
      {good + "\n[fusion]\ngate_chi2 = -1\n", "key 'gate_chi2' must be > 0"},
      {good + "\n[fusion]\nmodel = \"jerk\"\n", "'model'"},
      {good + "\n[association]\nwindow = 2\n", "key 'window' must be >= min_consistent"},
      {good + "\n[triangulation]\nmethod = \"best\"\n", "'method'"},
      {good + "\n[sigma]\naircraft_type = \"a380\"\n",
       "\"a380\" is not \"unknown\" or a known type"},
      {good + "\n[sigma]\nsystematik = true\n", "unknown key 'systematik'"},
      {replace("name = \"remote\"", "name = \"master\""), "configured twice"},
      {replace("calibration = \"remote.toml\"", "calibration = \"master.toml\""),
       "calibration of camera 'master'"},
      {replace("stall_after_s = 2.0", "stall_after_s = -1"), "stall_after_s"},
      {replace("stall_after_s = 2.0", "v4l2_format = \"rgb\""), "v4l2_format"},
      {replace("stall_after_s = 2.0", "latency_ms = -5"), "latency_ms must be in [0, 5000]"},
      {good.substr(0, good.find("[[camera]]\nname = \"remote\"")), "needs two"},
      {good + "\nnot toml at all ==\n", "syntax"},
      {good + "\n[side_camera]\nurl = \"http://127.0.0.1:3/c\"\nheight = 480\n", "'width'"},
      {good + "\n[side_camera]\nurl = \"http://127.0.0.1:3/c\"\nwidth = 640\nheight = "
              "480\nframes = 5\nframes_before = 6\n",
       "'frames_before'"},
      {good + "\n[side_camera]\nname = \"master\"\nurl = \"http://127.0.0.1:3/c\"\nwidth = "
              "640\nheight = 480\n",
       "name of a [[camera]]"},
      {good + "\n[side_camera]\nurl = \"http://127.0.0.1:3/c\"\nwidth = 640\nheight = "
              "480\nframe = 30\n",
       "unknown key 'frame'"},
  };
  const std::string credentials =
      inst.dir.Write("cred", "user = \"u\"\npassword = \"pw-Secret-3\"\n");
  const std::string outbox = fmt::format("\n[outbox]\ncredentials = \"{}\"\n", credentials);
  cases.insert(
      cases.end(),
      {{good + outbox + "url = \"scp://127.0.0.1/up/\"\n", "unknown scheme"},
       {good + outbox + "url = \"ftp://127.0.0.1/up/\"\n", "allow_plain_ftp"},
       {good + outbox + "url = \"sftp://127.0.0.1/up/\"\n", "host_key_sha256"},
       {good + "\n[outbox]\nurl = \"ftps://127.0.0.1/up/\"\n", "'credentials'"},
       {good + "\n[outbox]\nurl = \"ftps://127.0.0.1/up/\"\ncredentials = \"nope\"\n", "nope"},
       {good + outbox + "url = \"ftps://127.0.0.1/up/\"\n", "chmod 600"}});
  ::chmod(credentials.c_str(), 0644);
  for (const auto& [text, want] : cases) {
    inst.Write(text);
    const auto [rc, out] = Shell(Binary() + " run --check-config --config " + inst.Path());
    EXPECT_EQ(rc, 78) << want << "\n" << out;
    EXPECT_NE(out.find(want), std::string::npos) << want << "\n" << out;
    EXPECT_NE(out.find("deptrack.toml"), std::string::npos) << out;  // the file is named
    // The service itself refuses to start with it, the same way.
    const auto [rc_run, out_run] = Shell(Binary() + " run --config " + inst.Path());
    EXPECT_EQ(rc_run, 78) << want << "\n" << out_run;
  }
}

TEST(OperatingHours, TheWindowIsLocalTimeWithDaylightSaving) {
  OperatingHours h;
  h.time_zone = "America/Chicago";
  h.start_min = 6 * 60;
  h.end_min = 21 * 60;
  ApplyTimeZone(h);
  const auto at = [](const char* utc) { return ParseUtc(utc)->t; };
  // 11:30 UTC is 06:30 in summer (CDT, UTC-5) but 05:30 in winter (CST).
  EXPECT_TRUE(InOperatingHours(h, at("2026-07-01T11:30:00Z")));
  EXPECT_FALSE(InOperatingHours(h, at("2026-01-15T11:30:00Z")));
  EXPECT_TRUE(InOperatingHours(h, at("2026-01-15T12:30:00Z")));
  // The end is exclusive: 21:00 local in winter is 03:00 UTC the next day.
  EXPECT_TRUE(InOperatingHours(h, at("2026-01-16T02:59:00Z")));
  EXPECT_FALSE(InOperatingHours(h, at("2026-01-16T03:00:00Z")));
  // The spring-forward day: 06:00 CDT is 11:00 UTC on 2026-03-08.
  EXPECT_FALSE(InOperatingHours(h, at("2026-03-08T10:59:00Z")));
  EXPECT_TRUE(InOperatingHours(h, at("2026-03-08T11:00:00Z")));
  EXPECT_EQ(LocalDay(at("2026-01-16T02:59:00Z")), "2026-01-15");
  // A window across midnight, and one that is always on.
  h.start_min = 22 * 60;
  h.end_min = 4 * 60;
  EXPECT_TRUE(InOperatingHours(h, at("2026-01-15T05:00:00Z")));   // 23:00 CST
  EXPECT_TRUE(InOperatingHours(h, at("2026-01-15T09:30:00Z")));   // 03:30 CST
  EXPECT_FALSE(InOperatingHours(h, at("2026-01-15T18:00:00Z")));  // 12:00 CST
  h.end_min = h.start_min;
  EXPECT_TRUE(InOperatingHours(h, at("2026-01-15T18:00:00Z")));
  EXPECT_THROW(ApplyTimeZone({"Nowhere/Atlantis", 0, 0}), ConfigError);
}

nlohmann::ordered_json SampleStatus() {
  return nlohmann::ordered_json::parse(R"({
    "time_utc": "2026-12-20T13:00:00.000Z", "state": "running",
    "cameras": [
      {"name": "master", "state": "streaming", "fps": 29.5, "last_frame_age_s": 0.03,
       "frames": 1200, "reconnects": 0, "stalls": 0, "frozen": 0, "failed_connects": 0,
       "refused": 0, "frames_dropped": 2, "bad_frames": 4, "tracker_resets": 1},
      {"name": "re\"mote", "state": "reconnecting", "fps": 0.0, "last_frame_age_s": null,
       "frames": 0, "reconnects": 3, "stalls": 1, "frozen": 2, "failed_connects": 7,
       "refused": 0, "frames_dropped": 0}],
    "latency_ms": {"p50": 12.5, "p99": 40.0, "samples": 300},
    "stages_running": 5, "stages_total": 5, "stages_stuck": 1, "fusion_faults": 2,
    "departures": {"today": 4, "total": 9, "last": null},
    "outbox": {"backlog": {"departures_pending": 3, "archives_ready": 1, "bytes_ready": 2048,
                           "departures_failed": 0},
               "uploaded": {"archives": 5, "departures": 50}}})");
}

TEST(HealthMetrics, PrometheusTextCarriesEveryCameraAndTheDepartures) {
  const std::string text = PrometheusText(SampleStatus());
  for (const char* want : {
           "# TYPE deptrack_camera_up gauge",
           "deptrack_camera_up{camera=\"master\"} 1",
           "deptrack_camera_up{camera=\"re\\\"mote\"} 0",  // the label value escaped
           "deptrack_camera_fps{camera=\"master\"} 29.5",
           "# TYPE deptrack_camera_reconnects_total counter",
           "deptrack_camera_reconnects_total{camera=\"re\\\"mote\"} 3",
           "deptrack_camera_frozen_total{camera=\"re\\\"mote\"} 2",
           "deptrack_camera_stalls_total{camera=\"re\\\"mote\"} 1",
           "deptrack_camera_frames_dropped_total{camera=\"master\"} 2",
           "deptrack_camera_last_frame_age_seconds{camera=\"master\"} 0.03",
           "deptrack_departures_today 4",
           "# TYPE deptrack_departures_total counter",
           "deptrack_departures_total 9",
           "deptrack_outbox_departures_pending 3",
           "deptrack_outbox_archives_ready 1",
           "deptrack_outbox_bytes_ready 2048",
           "# TYPE deptrack_outbox_uploaded_archives_total counter",
           "deptrack_outbox_uploaded_archives_total 5",
           "deptrack_stages_running 5",
           "deptrack_camera_bad_frames_total{camera=\"master\"} 4",
           "deptrack_camera_tracker_resets_total{camera=\"master\"} 1",
           "deptrack_stages_stuck 1",
           "# TYPE deptrack_fusion_faults_total counter",
           "deptrack_fusion_faults_total 2",
           "deptrack_running 1",
           "deptrack_state_latency_seconds{quantile=\"0.99\"} 0.04",
       })
    EXPECT_NE(text.find(want), std::string::npos) << want << "\n" << text;
  // A camera with no frame yet has no age: left out, not shown as 0.
  EXPECT_EQ(text.find("deptrack_camera_last_frame_age_seconds{camera=\"re"), std::string::npos)
      << text;
  // Outside the operating hours: no camera metrics at all, the service's own still there.
  const std::string idle = PrometheusText(nlohmann::ordered_json::parse(
      R"({"state": "outside-hours", "cameras": [], "departures": {"today": 0, "total": 2}})"));
  EXPECT_EQ(idle.find("deptrack_camera_"), std::string::npos) << idle;
  EXPECT_NE(idle.find("deptrack_running 0"), std::string::npos) << idle;
  EXPECT_NE(idle.find("deptrack_departures_total 2"), std::string::npos) << idle;
}

TEST(HealthEndpoint, ServesTheLastSnapshotOverHttpAndASilentClientBlocksNoOne) {
  HealthEndpoint http("127.0.0.1", 0);
  ASSERT_GT(http.port(), 0);
  httplib::Client client("127.0.0.1", http.port());
  client.set_connection_timeout(5, 0);
  client.set_read_timeout(5, 0);
  auto before = client.Get("/status");
  ASSERT_TRUE(before) << httplib::to_string(before.error());
  EXPECT_EQ(before->status, 200);
  EXPECT_EQ(before->body, "{}\n");  // nothing published yet

  http.Publish(SampleStatus());
  // Clients that connect and say nothing hold no worker for long: a
  // request behind them is still answered.
  std::vector<int> silent;
  for (int i = 0; i < 4; ++i) {
    const int fd = testing::ConnectTcp(http.port());
    ASSERT_GE(fd, 0);
    silent.push_back(fd);
  }
  auto status = client.Get("/status");
  ASSERT_TRUE(status) << httplib::to_string(status.error());
  EXPECT_EQ(status->status, 200);
  EXPECT_EQ(status->get_header_value("Content-Type"), "application/json");
  EXPECT_EQ(nlohmann::json::parse(status->body)["cameras"][1]["reconnects"], 3);
  auto metrics = client.Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_EQ(metrics->status, 200);
  EXPECT_NE(metrics->get_header_value("Content-Type").find("version=0.0.4"), std::string::npos);
  EXPECT_NE(metrics->body.find("deptrack_departures_today 4"), std::string::npos);
  auto missing = client.Get("/nothing-here");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
  for (const int fd : silent) ::close(fd);
  // The port is taken now: a second endpoint on it is refused, by name.
  try {
    HealthEndpoint again("127.0.0.1", http.port());
    ADD_FAILURE() << "a second endpoint listened on a taken port";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("127.0.0.1:" + std::to_string(http.port())),
              std::string::npos)
        << e.what();
  }
}

TEST(SystemdUnit, VerifiesAndIsHardenedToTwoOrBetter) {
  if (Shell("command -v systemd-analyze").first != 0) GTEST_SKIP() << "no systemd-analyze here";
  testing::TempDir dir;
  // The unit as shipped, with the executable where this build has it.
  std::string unit = testing::ReadFile(testing::RepoPath("systemd/deptrack.service"));
  unit = ReplaceAll(unit, "/usr/local/bin/deptrack", Binary());
  const std::string path = dir.Write("deptrack.service", unit);
  const auto [vrc, vout] = Shell("systemd-analyze verify " + path);
  EXPECT_EQ(vrc, 0) << vout;
  EXPECT_EQ(vout.find("deptrack.service:"), std::string::npos) << vout;  // no complaint about it
  const auto [src, sout] = Shell("systemd-analyze security --offline=yes " + path);
  const std::string prefix = "exposure level for deptrack.service: ";
  const auto at = sout.find(prefix);
  ASSERT_NE(at, std::string::npos) << sout;
  const double score = std::stod(sout.substr(at + prefix.size()));
  std::printf("systemd-analyze security --offline=yes: %.1f\n", score);
  EXPECT_LE(score, 2.0) << sout;
  for (const char* key :
       {"Type=notify", "WatchdogSec=", "Restart=on-failure", "RestartPreventExitStatus=78",
        "ProtectSystem=strict", "ReadWritePaths=/var/lib/deptrack", "NoNewPrivileges=yes",
        "PrivateTmp=yes", "User=deptrack"})
    EXPECT_NE(unit.find(key), std::string::npos) << key;
}

// Datagrams a service sends to $NOTIFY_SOCKET, read as they come (as
// systemd does: a sender blocks when the socket's queue is full).
class NotifySocket {
 public:
  explicit NotifySocket(const std::string& path) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
    ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a);
    timeval tv{0, 100'000};
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    reader_ = std::thread([this] {
      char buf[4096];
      while (!stop_.load()) {
        const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
        if (n <= 0) continue;  // the receive timeout: look at stop_ again
        const std::lock_guard lock(m_);
        messages_.emplace_back(buf, static_cast<std::size_t>(n));
      }
    });
  }
  ~NotifySocket() {
    stop_.store(true);
    reader_.join();
    ::close(fd_);
  }
  bool Saw(const std::string& what) {
    const std::lock_guard lock(m_);
    for (const auto& m : messages_)
      if (m.find(what) != std::string::npos) return true;
    return false;
  }

 private:
  int fd_ = -1;
  std::atomic<bool> stop_{false};
  std::mutex m_;
  std::vector<std::string> messages_;
  std::thread reader_;
};

template <typename P>
bool WaitUntil(P pred, double timeout_s) {
  const auto until = Steady::now() + std::chrono::duration<double>(timeout_s);
  while (Steady::now() < until) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return pred();
}

nlohmann::json Status(const std::string& path) {
  try {
    return nlohmann::json::parse(testing::ReadFile(path));
  } catch (...) {
    return {};
  }
}

// Real cameras: ffmpeg serving the rendered departure's MJPEG frames as
// Axis cameras do, at their own pace (-re), once; a third (the side
// camera) serves the remote camera's video. One camera: video `i` of the
// clip from `from_s` on (a camera brought back mid-departure resumes where
// the departure is).
std::unique_ptr<testing::ChildProcess> StartCamera(const Installation& inst, const std::string& url,
                                                   std::size_t i, double from_s = 0.0,
                                                   const testing::DepartureClip& clip = Clip()) {
  return std::make_unique<testing::ChildProcess>(
      std::vector<std::string>{
          "ffmpeg", "-hide_banner", "-loglevel", "error", "-re", "-ss", std::to_string(from_s),
          "-i", clip.videos[std::min<std::size_t>(i, 1)], "-c:v", "copy", "-f", "mpjpeg",
          "-content_type", "multipart/x-mixed-replace;boundary=ffmpeg", "-listen", "1", url},
      (inst.dir.path() / fmt::format("camera{}-{:.0f}.log", i, from_s)).string());
}

std::vector<std::unique_ptr<testing::ChildProcess>> StartCameras(
    const Installation& inst, const std::vector<std::string>& urls) {
  std::vector<std::unique_ptr<testing::ChildProcess>> cameras;
  for (std::size_t i = 0; i < urls.size(); ++i) cameras.push_back(StartCamera(inst, urls[i], i));
  return cameras;
}

std::vector<std::string> CameraUrls(int n = 2) {
  std::vector<std::string> urls;
  for (int i = 0; i < n; ++i)
    urls.push_back("http://127.0.0.1:" + std::to_string(testing::FreeTcpPort()) + "/video.cgi");
  return urls;
}

// The departure folders under root (not the temporary ones), by name.
std::vector<fs::path> DepartureFolders(const fs::path& root) {
  std::vector<fs::path> folders;
  if (fs::exists(root))
    for (const auto& e : fs::directory_iterator(root))
      if (e.path().filename().string().front() != '.') folders.push_back(e.path());
  std::sort(folders.begin(), folders.end());
  return folders;
}

// A departure folder is complete when its metadata lists every other file
// of it with the size and hash it has.
void ExpectComplete(const fs::path& folder) {
  SCOPED_TRACE(folder.string());
  const auto meta = nlohmann::json::parse(testing::ReadFile((folder / "departure.json").string()));
  std::set<std::string> listed = {"departure.json"};
  for (const auto& f : meta["files"]) {
    const fs::path p = folder / f["name"].get<std::string>();
    ASSERT_TRUE(fs::exists(p)) << p;
    EXPECT_EQ(fs::file_size(p), f["bytes"].get<std::uintmax_t>()) << p;
    EXPECT_EQ(hash::Sha256HexOfFile(p.string()), f["sha256"]) << p;
    listed.insert(f["name"].get<std::string>());
  }
  for (const auto& e : fs::directory_iterator(folder))
    EXPECT_TRUE(listed.count(e.path().filename().string())) << e.path() << " is not listed";
}

// The real service against two real cameras: ffmpeg serving the rendered
// departure's MJPEG frames as Axis cameras do, at their own pace (-re).
TEST(Service, RecordsTheDepartureOnSigtermAndKeepsItsConfigurationOnABadSighup) {
  const auto urls = CameraUrls();
  Installation inst(Clip().cals, urls);
  const int http_port = testing::FreeTcpPort();
  inst.config =
      ReplaceAll(inst.config, "http_port = 0", "http_port = " + std::to_string(http_port));
  inst.Write(inst.config);
  const std::string log = (inst.dir.path() / "service.log").string();
  NotifySocket notify((inst.dir.path() / "notify.sock").string());
  testing::ChildProcess service(
      {"env", "NOTIFY_SOCKET=" + (inst.dir.path() / "notify.sock").string(),
       "WATCHDOG_USEC=2000000", Binary(), "run", "--config", inst.Path()},
      log);
  const std::string status = (inst.dir.path() / "data" / "status.json").string();
  // The cameras are down at first: the service waits for them.
  ASSERT_TRUE(WaitUntil([&] { return Status(status).contains("cameras"); }, 20))
      << testing::ReadFile(log);
  EXPECT_FALSE(notify.Saw("READY=1"));
  const auto cameras = StartCameras(inst, urls);
  ASSERT_TRUE(WaitUntil([&] { return notify.Saw("READY=1"); }, 20)) << testing::ReadFile(log);
  EXPECT_TRUE(notify.Saw("STATUS=master streaming, remote streaming"));
  EXPECT_TRUE(WaitUntil([&] { return notify.Saw("WATCHDOG=1"); }, 5));
  // The status file of the round that said READY=1 may have been written
  // just before the second camera came up: the next one says so.
  const auto streaming = [&] {
    const auto j = Status(status);
    if (!j.contains("cameras") || j["cameras"].size() != 2u) return false;
    for (const auto& c : j["cameras"])
      if (c["state"] != "streaming") return false;
    return true;
  };
  EXPECT_TRUE(WaitUntil(streaming, 5)) << testing::ReadFile(status);
  const auto s = Status(status);
  ASSERT_EQ(s["cameras"].size(), 2u) << s.dump(2);
  EXPECT_EQ(s["state"], "running");
  for (const auto& c : s["cameras"]) {
    EXPECT_EQ(c["state"], "streaming") << c.dump();
    EXPECT_EQ(c["frames_dropped"], 0);
    EXPECT_EQ(c["bad_frames"], 0);
    EXPECT_EQ(c["tracker_resets"], 0);
  }
  EXPECT_EQ(s["fusion_faults"], 0);
  EXPECT_EQ(s["stages_stuck"], 0);

  // The same, and Prometheus text, from the health endpoint.
  httplib::Client client("127.0.0.1", http_port);
  client.set_read_timeout(5, 0);
  auto metrics = client.Get("/metrics");
  ASSERT_TRUE(metrics) << httplib::to_string(metrics.error());
  EXPECT_NE(metrics->body.find("deptrack_camera_up{camera=\"remote\"} 1"), std::string::npos)
      << metrics->body;
  EXPECT_NE(metrics->body.find("deptrack_running 1"), std::string::npos) << metrics->body;

  // A bad configuration on SIGHUP is refused; the cameras go on.
  inst.Write(inst.config + "\n[tracker]\nno_such_key = 1\n");
  service.Signal(SIGHUP);
  ASSERT_TRUE(WaitUntil(
      [&] {
        return testing::ReadFile(log).find("new configuration is refused") != std::string::npos;
      },
      10))
      << testing::ReadFile(log);
  EXPECT_NE(testing::ReadFile(log).find("no_such_key"), std::string::npos);
  const std::int64_t frames_before = Status(status)["cameras"][0]["frames"];
  ASSERT_TRUE(WaitUntil(
      [&] {
        return Status(status)["cameras"][0]["frames"].get<std::int64_t>() > frames_before + 10;
      },
      10));
  EXPECT_TRUE(service.Running());

  // SIGTERM in the middle of the departure: it is written, then the
  // service exits 0.
  std::this_thread::sleep_for(std::chrono::seconds(3));
  service.Signal(SIGTERM);
  const int rc = service.Wait(30);
  ASSERT_TRUE(WIFEXITED(rc)) << testing::ReadFile(log);
  EXPECT_EQ(WEXITSTATUS(rc), 0) << testing::ReadFile(log);
  EXPECT_TRUE(notify.Saw("STOPPING=1"));
  const auto folders = DepartureFolders(inst.dir.path() / "data" / "departures");
  ASSERT_GE(folders.size(), 1u) << testing::ReadFile(log);
  ExpectComplete(folders.back());
  const auto meta =
      nlohmann::json::parse(testing::ReadFile((folders.back() / "departure.json").string()));
  EXPECT_GT(meta["states"]["smoothed"].get<int>(), 20) << meta.dump(2);
  EXPECT_EQ(meta["calibrations"].size(), 2u);
  EXPECT_EQ(meta["end"], "stream-ended");  // closed by the stop
  ASSERT_EQ(meta["camera_health"]["cameras"].size(), 2u) << meta.dump(2);
  EXPECT_GT(meta["camera_health"]["cameras"][0]["frames"].get<int>(), 50) << meta.dump(2);
  EXPECT_TRUE(fs::exists(folders.back() / "configuration.toml"));
  EXPECT_TRUE(fs::exists(folders.back() / "smoothed.csv"));
  EXPECT_EQ(Status(status)["departures"]["total"], folders.size());
  // The pair's synchronisation, checked on the departure, in its metadata
  // and the status.
  ASSERT_EQ(meta["synchronisation"].size(), 1u) << meta.dump(2);
  EXPECT_EQ(meta["synchronisation"][0]["camera"], "remote");
  EXPECT_TRUE(meta["synchronisation"][0].contains("offset_s"));
  EXPECT_EQ(Status(status)["synchronisation"], meta["synchronisation"]);
}

// A camera killed in the middle of a departure and brought back: the
// service reconnects, the departure is kept whole (one folder, not two) and
// its metadata says what happened to the camera. Once with the master on
// GStreamer's RTSP server (the camera killed is the RTSP server), once with
// the remote's MJPEG server killed.
void LoseACameraMidDeparture(bool rtsp) {
  SCOPED_TRACE(rtsp ? "RTSP master killed" : "MJPEG remote killed");
  auto urls = CameraUrls();
  const int rtsp_port = testing::FreeTcpPort();
  if (rtsp) urls[0] = "rtsp://127.0.0.1:" + std::to_string(rtsp_port) + "/cam";
  const std::size_t lost = rtsp ? 0 : 1, kept = 1 - lost;
  const auto& clip = LongClip();
  Installation inst(clip.cals, urls);
  // Long enough for the camera's outage (kill, backoff, restart).
  inst.Write(ReplaceAll(inst.config, "end_after_s = 3.0", "end_after_s = 6.0"));
  const std::string log = (inst.dir.path() / "service.log").string();
  const std::string status = (inst.dir.path() / "data" / "status.json").string();
  const fs::path root = inst.dir.path() / "data" / "departures";
  // An RTSP camera playing `video` (from its start for each client; once
  // only, then gone, with `once`: a real camera does not show a departure
  // again, and a replay in the departure's last seconds would draw it out).
  const auto rtsp_camera = [&](const std::string& video, const std::string& name, bool once) {
    const auto& image = clip.cals[0].image;
    auto p = std::make_unique<testing::ChildProcess>(
        std::vector<std::string>{
            "/usr/bin/python3", testing::RepoPath("tests/support/rtsp_server.py"),
            std::to_string(rtsp_port), "cam", "file:" + video, std::to_string(image.width),
            std::to_string(image.height), "15", once ? "once" : ""},
        (inst.dir.path() / (name + ".log")).string());
    EXPECT_TRUE(testing::WaitForTcpPort(rtsp_port, 20)) << "the RTSP server did not start";
    return p;
  };
  // Both cameras wait before the service starts and play from their start
  // when it connects: its first attempts find both, and their pictures are
  // of the same instant (the stamps are the arrival's).
  std::vector<std::unique_ptr<testing::ChildProcess>> cameras(2);
  cameras[0] =
      rtsp ? rtsp_camera(clip.videos[0], "rtsp", false) : StartCamera(inst, urls[0], 0, 0.0, clip);
  cameras[1] = StartCamera(inst, urls[1], 1, 0.0, clip);
  // (Not probed: ffmpeg's server serves one connection.) A first attempt
  // that comes too early fails for both, and both are tried again together.
  testing::ChildProcess service({Binary(), "run", "--config", inst.Path()}, log);
  const auto started = std::chrono::steady_clock::now();
  const auto states = [&] {
    const auto j = Status(status);
    return j.contains("latency_ms") ? j["latency_ms"]["samples"].get<std::int64_t>() : 0;
  };
  // The departure is being tracked: 3-D states are coming.
  ASSERT_TRUE(WaitUntil([&] { return states() > 15; }, 20)) << testing::ReadFile(log);
  cameras[lost]->Kill();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  // Back where the departure is by now.
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  if (rtsp) {
    const std::string rest = (inst.dir.path() / "rest.avi").string();
    const auto [rc, out] =
        Shell(fmt::format("ffmpeg -hide_banner -loglevel error -ss {:.3f} -i {} "
                          "-c copy {} 2>&1",
                          elapsed, clip.videos[0], rest));
    ASSERT_EQ(rc, 0) << out;
    cameras[lost] = rtsp_camera(rest, "rtsp-again", true);
  } else {
    cameras[lost] = StartCamera(inst, urls[lost], lost, elapsed, clip);
  }
  ASSERT_TRUE(WaitUntil([&] { return DepartureFolders(root).size() == 1; }, 60))
      << testing::ReadFile(log);
  // The cameras' clip is over; anything after would be a second folder.
  std::this_thread::sleep_for(std::chrono::seconds(1));
  const auto folders = DepartureFolders(root);
  ASSERT_EQ(folders.size(), 1u) << testing::ReadFile(log);
  ExpectComplete(folders[0]);
  const auto meta =
      nlohmann::json::parse(testing::ReadFile((folders[0] / "departure.json").string()));
  EXPECT_EQ(meta["end"], "tracks-ended") << meta.dump(2);
  EXPECT_GT(meta["states"]["smoothed"].get<int>(), 20) << meta.dump(2);
  // The health window runs to the writing, after both clips ended: each
  // camera's stream then closed too, and when the restarted camera's clip
  // ends before or after the departure is written depends on how fast
  // that camera came back, so the counters say only that the lost camera
  // was lost. Where in the departure it was lost is its longest gap: the
  // kill, half a second, the new server's start and the backoff, against
  // frame periods for the camera that stayed.
  const auto& health = meta["camera_health"];
  EXPECT_GE(health["faults"].get<int>(), 1) << health.dump(2);
  EXPECT_GE(health["cameras"][lost]["reconnects"].get<int>(), 1) << health.dump(2);
  const auto gap = [&](std::size_t camera) {
    for (const auto& c : meta["cameras"])
      if (c["name"] == health["cameras"][camera]["name"]) return c["longest_gap_s"].get<double>();
    ADD_FAILURE() << "no observations of camera " << camera << ": " << meta.dump(2);
    return 0.0;
  };
  EXPECT_GT(gap(lost), 1.0) << meta.dump(2) << testing::ReadFile(log);
  EXPECT_LT(gap(kept), gap(lost)) << meta["cameras"].dump(2);
  // Both cameras' observations are in it, from before and after the outage.
  for (const auto& c : meta["cameras"]) EXPECT_GT(c["detections"].get<int>(), 30) << c.dump();
  service.Signal(SIGTERM);
  EXPECT_EQ(service.Wait(30), 0) << testing::ReadFile(log);
}

TEST(Service, AnRtspCameraLostMidDepartureIsReconnectedAndTheDepartureKeptAndMarked) {
  LoseACameraMidDeparture(true);
}

TEST(Service, AnMjpegCameraLostMidDepartureIsReconnectedAndTheDepartureKeptAndMarked) {
  LoseACameraMidDeparture(false);
}

// The operating hours on a simulated clock (20× real time): the service
// waits outside the window, starts the cameras when it opens, and when it
// closes in the middle of a departure writes that departure, stops the
// cameras and counts it as the day's.
TEST(Service, TheOperatingWindowOpensAndClosesOnASimulatedClock) {
  const auto urls = CameraUrls();
  Installation inst(Clip().cals, urls);
  // 06:00 to 06:03 Chicago time (CDT on 2026-06-01, UTC-5); the clock
  // starts at 05:58:30: 4.5 s outside, then 9 s inside.
  inst.Write(inst.config +
             "\n[hours]\ntime_zone = \"America/Chicago\"\nstart = \"06:00\"\nend = \"06:03\"\n");
  const std::string log = (inst.dir.path() / "service.log").string();
  const std::string status = (inst.dir.path() / "data" / "status.json").string();
  const fs::path root = inst.dir.path() / "data" / "departures";
  NotifySocket notify((inst.dir.path() / "notify.sock").string());
  const auto cameras = StartCameras(inst, urls);  // they wait for the service to connect
  const auto state = [&] {
    const auto j = Status(status);
    return j.is_object() ? j.value("state", "") : "";
  };
  const auto states = [&] {
    const auto j = Status(status);
    return j.contains("latency_ms") ? j["latency_ms"]["samples"].get<std::int64_t>() : 0;
  };
  testing::ChildProcess service(
      {"env", "NOTIFY_SOCKET=" + (inst.dir.path() / "notify.sock").string(), Binary(), "run",
       "--config", inst.Path(), "--clock-start", "2026-06-01T10:58:30Z", "--clock-rate", "20"},
      log);
  ASSERT_TRUE(WaitUntil([&] { return state() == "outside-hours"; }, 20)) << testing::ReadFile(log);
  EXPECT_EQ(Status(status)["cameras"].size(), 0u);
  EXPECT_TRUE(WaitUntil([&] { return notify.Saw("READY=1"); }, 5)) << testing::ReadFile(log);
  // The window opens: the cameras are read and the departure tracked.
  ASSERT_TRUE(WaitUntil([&] { return state() == "running"; }, 20)) << testing::ReadFile(log);
  EXPECT_GE(Status(status)["time_utc"].get<std::string>(), "2026-06-01T11:00:00");
  ASSERT_TRUE(WaitUntil([&] { return states() > 10; }, 20)) << testing::ReadFile(log);
  EXPECT_TRUE(DepartureFolders(root).empty());
  // It closes at 06:03 with the aircraft still in view: the departure is
  // written (closed by the end of the stream) and the day counts it.
  ASSERT_TRUE(WaitUntil([&] { return state() == "outside-hours"; }, 30)) << testing::ReadFile(log);
  ASSERT_EQ(DepartureFolders(root).size(), 1u) << testing::ReadFile(log);
  ExpectComplete(DepartureFolders(root)[0]);
  const auto meta = nlohmann::json::parse(
      testing::ReadFile((DepartureFolders(root)[0] / "departure.json").string()));
  EXPECT_EQ(meta["end"], "stream-ended") << meta.dump(2);
  EXPECT_GT(meta["states"]["smoothed"].get<int>(), 10);
  EXPECT_EQ(Status(status)["departures"]["today"], 1);
  EXPECT_TRUE(WaitUntil(
      [&] { return notify.Saw("STATUS=outside operating hours; 1 departures today"); }, 5))
      << testing::ReadFile(log);
  EXPECT_NE(testing::ReadFile(log).find("outside operating hours: stopping"), std::string::npos);
  EXPECT_TRUE(service.Running());
  service.Signal(SIGTERM);
  EXPECT_EQ(service.Wait(30), 0) << testing::ReadFile(log);
  // A clock start that is not a date is refused.
  const auto [rc, out] =
      Shell(Binary() + " run --config " + inst.Path() + " --clock-start yesterday 2>&1");
  EXPECT_NE(rc, 0);
  EXPECT_NE(out.find("--clock-start"), std::string::npos) << out;
}

// The departure ends while the service runs (the cameras play it once and
// go quiet: the service closes it on its own), is on disk complete, and
// stays so through a SIGKILL; the restarted service counts it as today's.
TEST(Service, ADepartureThatEndedSurvivesASigkillAndTheRestartCountsIt) {
  const auto urls = CameraUrls(3);
  Installation inst(Clip().cals, urls);
  // With a side camera: its burst of colour frames is part of the departure.
  const auto& image = Clip().cals[1].image;
  // And an outbox: every departure to a real FTPS server as it is written.
  testing::FtpServerOptions ftp_options;
  ftp_options.tls = true;
  ftp_options.password = "ftp-Secret-71";
  testing::VsftpdServer ftp(inst.dir.path().string(), ftp_options);
  const std::string credentials =
      inst.dir.Write("outbox.credentials", "user = \"deptrack\"\npassword = \"ftp-Secret-71\"\n");
  ::chmod(credentials.c_str(), 0600);
  inst.Write(
      inst.config + "\n[side_camera]\nurl = \"" + urls[2] +
      "\"\nwidth = " + std::to_string(image.width) + "\nheight = " + std::to_string(image.height) +
      "\nstall_after_s = 2.0\nevery = 2\n" +
      fmt::format(
          "\n[outbox]\nurl = \"ftps://127.0.0.1:{}/\"\ncredentials = \"{}\"\nca_file = \"{}\"\n"
          "batch_departures = 1\nmin_free_mib = 0\nbox = \"kokc1\"\n",
          ftp.port(), credentials, ftp.ca_file()));
  const std::string log = (inst.dir.path() / "service.log").string();
  const std::string status = (inst.dir.path() / "data" / "status.json").string();
  const fs::path root = inst.dir.path() / "data" / "departures";
  auto service = std::make_unique<testing::ChildProcess>(
      std::vector<std::string>{Binary(), "run", "--config", inst.Path()}, log);
  ASSERT_TRUE(WaitUntil([&] { return Status(status).contains("cameras"); }, 20))
      << testing::ReadFile(log);
  const auto cameras = StartCameras(inst, urls);
  // 10 s of departure, then silence: closed end_after_s (3 s) after both
  // cameras went quiet, plus 3 s of their time.
  ASSERT_TRUE(WaitUntil([&] { return DepartureFolders(root).size() == 1; }, 60))
      << testing::ReadFile(log);
  const fs::path folder = DepartureFolders(root).front();
  ExpectComplete(folder);
  const auto meta = nlohmann::json::parse(testing::ReadFile((folder / "departure.json").string()));
  EXPECT_EQ(meta["end"], "tracks-ended") << meta.dump(2);
  EXPECT_GT(meta["states"]["smoothed"].get<int>(), 20);
  // The side camera's 30 frames, 10 from before the start, every 2nd; each a
  // colour JPEG of its picture size (ExpectComplete checked their hashes).
  const auto& side = meta["side_camera"];
  ASSERT_TRUE(side.is_object()) << meta.dump(2);
  EXPECT_EQ(side["name"], "side");
  EXPECT_EQ(side["complete"], true) << side.dump(2);
  ASSERT_EQ(side["frames"].size(), 30u) << side.dump(2);
  // Those before the start come first: up to 10 (the cameras started
  // together here, and the departure opens soon after, so fewer may exist).
  const std::string trigger = side["trigger_utc"];
  std::size_t before = 0;
  for (std::size_t i = 0; i < side["frames"].size(); ++i) {
    const auto& f = side["frames"][i];
    const std::string utc = f["utc"];
    if (utc <= trigger) {
      EXPECT_EQ(before++, i) << utc << " " << trigger;
    }
    if (i > 0) {
      EXPECT_EQ(f["index"].get<int>() - side["frames"][i - 1]["index"].get<int>(), 2) << i;
    }
    const cv::Mat picture = cv::imread((folder / f["file"].get<std::string>()).string());
    ASSERT_EQ(picture.cols, image.width) << f.dump();
    ASSERT_EQ(picture.rows, image.height) << f.dump();
  }
  EXPECT_GE(before, 1u);
  EXPECT_LE(before, 10u);
  ASSERT_EQ(meta["camera_health"]["cameras"].size(), 3u);
  EXPECT_EQ(meta["camera_health"]["cameras"][2]["role"], "side");
  EXPECT_GT(meta["camera_health"]["cameras"][2]["frames"].get<int>(), 100);
  ASSERT_TRUE(WaitUntil([&] { return Status(status)["departures"]["today"] == 1; }, 5));
  // The outbox zipped it and the server holds it, byte for byte.
  ASSERT_TRUE(
      WaitUntil([&] { return Status(status)["outbox"]["uploaded"]["departures"] == 1; }, 30))
      << testing::ReadFile(status) << testing::ReadFile(log);
  const auto zips = [&] {
    std::vector<fs::path> z;
    for (const auto& e : fs::directory_iterator(ftp.root()))
      if (e.path().extension() == ".zip") z.push_back(e.path());
    return z;
  };
  ASSERT_EQ(zips().size(), 1u);
  {
    int err = 0;
    zip_t* za = zip_open(zips()[0].c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &err);
    ASSERT_NE(za, nullptr);
    int files = 0;
    for (const auto& e : fs::directory_iterator(folder)) {
      const std::string entry = folder.filename().string() + "/" + e.path().filename().string();
      zip_stat_t st;
      ASSERT_EQ(zip_stat(za, entry.c_str(), 0, &st), 0) << entry;
      std::string data(st.size, '\0');
      zip_file_t* f = zip_fopen(za, entry.c_str(), 0);
      ASSERT_EQ(zip_fread(f, data.data(), st.size), static_cast<zip_int64_t>(st.size));
      zip_fclose(f);
      EXPECT_TRUE(data == testing::ReadFile(e.path().string())) << entry;
      ++files;
    }
    EXPECT_GT(files, 30);  // the tracks and the side camera's 30 JPEGs
    zip_discard(za);
  }
  EXPECT_EQ(testing::ReadFile(status).find("ftp-Secret-71"), std::string::npos);
  EXPECT_EQ(testing::ReadFile(log).find("ftp-Secret-71"), std::string::npos);
  service->Kill();
  // Whatever it was doing, a SIGKILL leaves the ended departure whole.
  ExpectComplete(folder);
  service = std::make_unique<testing::ChildProcess>(
      std::vector<std::string>{Binary(), "run", "--config", inst.Path()}, log + ".2");
  ASSERT_TRUE(WaitUntil(
      [&] {
        return Status(status).contains("cameras") && Status(status)["departures"]["total"] == 0;
      },
      20))
      << testing::ReadFile(log + ".2");
  EXPECT_EQ(Status(status)["departures"]["today"], 1) << testing::ReadFile(status);
  EXPECT_EQ(DepartureFolders(root), std::vector<fs::path>{folder});
  // The outbox remembers it sent that one: nothing goes twice.
  ASSERT_TRUE(
      WaitUntil([&] { return Status(status)["outbox"]["uploaded"]["departures"] == 1; }, 10));
  EXPECT_EQ(zips().size(), 1u);
  service->Signal(SIGTERM);
  EXPECT_EQ(service->Wait(30), 0) << testing::ReadFile(log + ".2");
}

// kill -9 with a departure open: the restarted service writes it from its
// journal, marked recovered, losing at most its last second (what the
// journal had not yet flushed), and the journal goes.
TEST(Service, ADepartureOpenAtASigkillIsRecoveredFromItsJournalOnTheRestart) {
  const auto urls = CameraUrls();
  Installation inst(Clip().cals, urls);
  const std::string log = (inst.dir.path() / "service.log").string();
  const std::string status = (inst.dir.path() / "data" / "status.json").string();
  const fs::path root = inst.dir.path() / "data" / "departures";
  auto service = std::make_unique<testing::ChildProcess>(
      std::vector<std::string>{Binary(), "run", "--config", inst.Path()}, log);
  ASSERT_TRUE(WaitUntil([&] { return Status(status).contains("cameras"); }, 20))
      << testing::ReadFile(log);
  // The 20 s clip: states for some seconds however late a loaded machine
  // has the first.
  std::vector<std::unique_ptr<testing::ChildProcess>> cameras;
  for (std::size_t i = 0; i < urls.size(); ++i)
    cameras.push_back(StartCamera(inst, urls[i], i, 0.0, LongClip()));
  const auto states = [&] {
    const auto j = Status(status);
    return j.contains("latency_ms") ? j["latency_ms"]["samples"].get<std::int64_t>() : 0;
  };
  ASSERT_TRUE(WaitUntil([&] { return states() >= 120; }, 60)) << testing::ReadFile(log);
  ASSERT_TRUE(fs::exists(root / ".open-departure.journal"));
  const std::int64_t before_kill = states();
  service->Kill();
  cameras.clear();
  EXPECT_TRUE(DepartureFolders(root).empty());
  service = std::make_unique<testing::ChildProcess>(
      std::vector<std::string>{Binary(), "run", "--config", inst.Path()}, log + ".2");
  ASSERT_TRUE(WaitUntil([&] { return DepartureFolders(root).size() == 1; }, 20))
      << testing::ReadFile(log + ".2");
  const fs::path folder = DepartureFolders(root).front();
  ExpectComplete(folder);
  const auto meta = nlohmann::json::parse(testing::ReadFile((folder / "departure.json").string()));
  EXPECT_EQ(meta["end"], "recovered") << meta.dump(2);
  EXPECT_EQ(meta["complete"], false);
  // Every state but those of the last second (two cameras at 15 fps, one
  // state each frame), and the status's staleness (0.2 s).
  EXPECT_GE(meta["states"]["filtered"].get<std::int64_t>(), before_kill - 40) << meta.dump(2);
  EXPECT_EQ(meta["states"]["smoothed"], 0);
  EXPECT_FALSE(fs::exists(folder / "smoothed.csv"));  // the analysis takes filtered.csv
  EXPECT_TRUE(fs::exists(folder / "filtered.csv"));
  EXPECT_GE(meta["states"]["filtered"].get<std::int64_t>(), 80);
  for (const auto& cam : meta["cameras"]) EXPECT_GT(cam["detections"].get<int>(), 30) << cam;
  EXPECT_FALSE(fs::exists(root / ".open-departure.journal"));
  EXPECT_NE(testing::ReadFile(log + ".2").find("recovered from its journal"), std::string::npos);
  ASSERT_TRUE(WaitUntil([&] { return Status(status)["departures"]["total"] == 1; }, 10));
  service->Signal(SIGTERM);
  EXPECT_EQ(service->Wait(30), 0) << testing::ReadFile(log + ".2");
}

}  // namespace
}  // namespace deptrack::service
