// Live camera sources against real servers started on loopback: ffmpeg's
// HTTP server sending multipart MJPEG as an Axis camera does
// (multipart/x-mixed-replace). A server killed and brought back, one
// stopped (SIGSTOP) mid-stream, a frozen picture (a still image served on a
// loop: byte-identical JPEGs), a camera that never comes up, a port that
// accepts and then says nothing, and pictures of the wrong size. Waits in
// these tests are bounded by the source's own timeouts and backoff, which
// the tests set; the time a recovery took is printed, and asserted only
// against the promise (detected within 5 s, delivering within 10 s).
#include "deptrack/video/live_source.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <future>
#include <thread>

#include "deptrack/core/error.hpp"
#include "deptrack/pipeline/pipeline.hpp"
#include "deptrack/plan/plan.hpp"
#include "deptrack/site/site.hpp"
#include "support/live_reader.hpp"
#include "support/process.hpp"
#include "support/support.hpp"

namespace deptrack::video {
namespace {

using Steady = std::chrono::steady_clock;
using testing::ChildProcess;
using testing::Since;
using testing::SourceReader;
using testing::WaitFor;

// An Axis-style MJPEG server: ffmpeg encoding `input` (lavfi or a file) to
// JPEG, served once over HTTP (-listen 1 serves one client, then exits).
std::unique_ptr<ChildProcess> MjpegServer(int port, const std::string& log,
                                          const std::vector<std::string>& input) {
  std::vector<std::string> argv = {"ffmpeg", "-hide_banner", "-loglevel", "error", "-re"};
  argv.insert(argv.end(), input.begin(), input.end());
  for (const char* a : {"-c:v", "mjpeg", "-q:v", "5", "-f", "mpjpeg", "-content_type",
                        "multipart/x-mixed-replace;boundary=ffmpeg", "-listen", "1"})
    argv.emplace_back(a);
  argv.push_back("http://127.0.0.1:" + std::to_string(port) + "/axis-cgi/mjpg/video.cgi");
  return std::make_unique<ChildProcess>(argv, log);
}

std::vector<std::string> Moving(int w, int h) {
  return {"-f", "lavfi", "-i",
          "testsrc2=size=" + std::to_string(w) + "x" + std::to_string(h) + ":rate=15"};
}

LiveSourceOptions Options(int port, int w = 320, int h = 240) {
  LiveSourceOptions o;
  o.name = "test";
  o.url = "http://127.0.0.1:" + std::to_string(port) + "/axis-cgi/mjpg/video.cgi";
  o.size = {w, h};
  o.open_timeout_s = 2.0;
  o.stall_after_s = 2.0;
  o.frozen_after_s = 1.5;
  o.backoff_initial_s = 0.2;
  o.backoff_max_s = 1.0;
  return o;
}

// The first picture delivered after the source has recorded a loss.
std::optional<Frame> NextAfterALoss(LiveSource& source) {
  for (;;) {
    auto f = source.Next();
    if (!f || source.health().losses >= 1) return f;
  }
}

TEST(LiveSource, DeliversAnAxisStyleMjpegStreamWithStampsAndSequenceNumbers) {
  testing::TempDir dir;
  const int port = testing::FreeTcpPort();
  auto server = MjpegServer(port, (dir.path() / "server.log").string(), Moving(320, 240));
  LiveSource source(Options(port));
  EXPECT_EQ(source.expected_frames(), -1);
  TimeNs last_utc = 0;
  std::int64_t last_mono = 0;
  for (int i = 0; i < 30; ++i) {
    const auto f = source.Next();
    ASSERT_TRUE(f) << source.health().last_error;
    EXPECT_EQ(f->index, i);
    EXPECT_EQ(f->plane.type(), CV_8UC1);
    EXPECT_EQ(f->plane.cols, 320);
    EXPECT_EQ(f->plane.rows, 240);
    EXPECT_GT(f->utc, last_utc);
    EXPECT_GT(f->mono_ns, last_mono);
    last_utc = f->utc;
    last_mono = f->mono_ns;
  }
  // The system clock: an HTTP MJPEG stream carries no capture time.
  EXPECT_LT(std::abs(ToSeconds(NowUtc() - last_utc)), 5.0);
  const auto h = source.health();
  EXPECT_EQ(h.state, LinkState::kStreaming);
  EXPECT_EQ(h.frames, 30);
  EXPECT_EQ(h.connects, 1);
  EXPECT_EQ(h.losses, 0);
  EXPECT_FALSE(h.stream_clock);
}

TEST(LiveSource, AServerKilledMidStreamIsReconnectedWhenItComesBack) {
  testing::TempDir dir;
  const std::string log = (dir.path() / "server.log").string();
  const int port = testing::FreeTcpPort();
  auto server = MjpegServer(port, log, Moving(320, 240));
  LiveSource source(Options(port));
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(source.Next()) << source.health().last_error;
  server->Kill();
  // Down for 3 s; meanwhile Next() keeps trying, with backoff.
  auto restart = std::async(std::launch::async, [&] {
    std::this_thread::sleep_for(std::chrono::seconds(3));
    server = MjpegServer(port, log, Moving(320, 240));
    return Steady::now();
  });
  // Pictures already on their way may still come; the first after the
  // loss is of the new connection.
  const auto f = NextAfterALoss(source);
  const auto back = restart.get();
  ASSERT_TRUE(f);
  const double recovery_s = Since(back);
  std::printf("delivering again %.2f s after the server came back\n", recovery_s);
  EXPECT_LT(recovery_s, 10.0);                      // the promise
  EXPECT_EQ(f->index, source.health().frames - 1);  // the sequence counts on
  const auto h = source.health();
  EXPECT_EQ(h.connects, 2);
  EXPECT_EQ(h.losses, 1);
  EXPECT_GE(h.failed_opens, 1);  // it was tried while down
  EXPECT_EQ(h.closed + h.stalls, 1);
  EXPECT_FALSE(h.last_error.empty());
}

TEST(LiveSource, AStoppedServerIsAStallDetectedWithinItsTime) {
  testing::TempDir dir;
  const std::string log = (dir.path() / "server.log").string();
  const int port = testing::FreeTcpPort();
  auto server = MjpegServer(port, log, Moving(320, 240));
  LiveSource source(Options(port));
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(source.Next());
  SourceReader reader(source);
  ASSERT_GE(WaitFor([&] { return reader.frames > 5; }, 10), 0);
  server->Stop();
  const double detected_s = WaitFor([&] { return source.health().stalls >= 1; }, 10);
  std::printf("stall detected %.2f s after SIGSTOP\n", detected_s);
  ASSERT_GE(detected_s, 0) << source.health().last_error;
  EXPECT_LT(detected_s, 5.0);  // the promise
  EXPECT_NE(source.health().last_error.find("stalled"), std::string::npos);
  // Continued, the server finds its client gone and exits; a new one is
  // picked up.
  server->Continue();
  server->Kill();
  const int before = reader.frames;
  server = MjpegServer(port, log, Moving(320, 240));
  EXPECT_GE(WaitFor([&] { return reader.frames > before + 5; }, 15), 0);
  EXPECT_FALSE(reader.ended);
}

TEST(LiveSource, AFrozenPictureIsDetectedAndNotDelivered) {
  testing::TempDir dir;
  const std::string still = (dir.path() / "still.png").string();
  // A real still image, served on a loop: byte-identical JPEGs.
  ASSERT_EQ(std::system(("ffmpeg -hide_banner -loglevel error -f lavfi -i testsrc2=size=320x240 "
                         "-frames:v 1 -y " +
                         still)
                            .c_str()),
            0);
  const int port = testing::FreeTcpPort();
  auto server = MjpegServer(port, (dir.path() / "server.log").string(),
                            {"-loop", "1", "-framerate", "15", "-i", still});
  LiveSource source(Options(port));
  SourceReader reader(source);
  const double detected_s = WaitFor([&] { return source.health().frozen >= 1; }, 10);
  std::printf("frozen picture detected after %.2f s\n", detected_s);
  ASSERT_GE(detected_s, 0) << source.health().last_error;
  const auto h = source.health();
  EXPECT_EQ(h.frames, 1);  // the first picture, then none of its copies
  EXPECT_GT(h.repeated, 5);
  EXPECT_NE(h.last_error.find("identical pictures"), std::string::npos) << h.last_error;
}

TEST(LiveSource, ACameraThatNeverComesUpIsRetriedAndAStopEndsTheWaitAtOnce) {
  // Nothing listens on one port; on the other a socket accepts connections
  // and never answers (a camera whose web server hangs): the open must
  // time out rather than wait for ever.
  const int closed_port = testing::FreeTcpPort();
  int hung_port = 0;
  const int fd = testing::SilentListener(hung_port);
  for (const int port : {closed_port, hung_port}) {
    LiveSource source(Options(port));
    auto reader = std::make_unique<SourceReader>(source);
    EXPECT_GE(WaitFor([&] { return source.health().failed_opens >= 2; }, 15), 0) << port;
    EXPECT_EQ(reader->frames, 0);
    EXPECT_FALSE(source.health().last_error.empty());
    const auto t0 = Steady::now();
    reader.reset();  // Interrupt() and join
    EXPECT_LT(Since(t0), 2.0);
    EXPECT_EQ(source.health().state, LinkState::kStopped);
  }
  ::close(fd);
}

TEST(LiveSource, PicturesOfAnotherSizeThanTheCalibrationsAreRefused) {
  testing::TempDir dir;
  const int port = testing::FreeTcpPort();
  auto server = MjpegServer(port, (dir.path() / "server.log").string(), Moving(320, 240));
  LiveSource source(Options(port, 640, 480));
  SourceReader reader(source);
  ASSERT_GE(WaitFor([&] { return source.health().refused >= 1; }, 10), 0);
  EXPECT_EQ(reader.frames, 0);
  EXPECT_NE(source.health().last_error.find("320x240"), std::string::npos);
  EXPECT_NE(source.health().last_error.find("640x480"), std::string::npos);
}

// GStreamer's RTSP server (tests/support/rtsp_server.py), H.264 or JPEG.
std::unique_ptr<ChildProcess> RtspServer(int port, const std::string& codec, const std::string& log,
                                         int w = 320, int h = 240) {
  auto p = std::make_unique<ChildProcess>(
      std::vector<std::string>{
          "/usr/bin/python3", testing::RepoPath("tests/support/rtsp_server.py"),
          std::to_string(port), "cam", codec, std::to_string(w), std::to_string(h), "15"},
      log);
  if (!testing::WaitForTcpPort(port, 20)) ADD_FAILURE() << "the RTSP server did not start: " << log;
  return p;
}

std::string RtspUrl(int port) { return "rtsp://127.0.0.1:" + std::to_string(port) + "/cam"; }

TEST(LiveSource, DeliversRtspStreamsInH264AndMjpeg) {
  for (const std::string codec : {"h264", "mjpeg"}) {
    testing::TempDir dir;
    const int port = testing::FreeTcpPort();
    const std::string log = (dir.path() / "rtsp.log").string();
    auto server = RtspServer(port, codec, log);
    auto o = Options(port);
    o.url = RtspUrl(port);
    o.open_timeout_s = 5;
    LiveSource source(o);
    TimeNs last = 0;
    for (int i = 0; i < 30; ++i) {
      const auto f = source.Next();
      ASSERT_TRUE(f) << codec << ": " << source.health().last_error << "\n"
                     << testing::ReadFile(log);
      EXPECT_EQ(f->plane.cols, 320);
      EXPECT_EQ(f->plane.rows, 240);
      EXPECT_GT(f->utc, last) << codec << " frame " << i;
      last = f->utc;
    }
    const auto h = source.health();
    std::printf("%s over RTSP: stamps from %s clock\n", codec.c_str(),
                h.stream_clock ? "the stream's (RTCP)" : "the system");
    // Server and client share this machine's clock: either way the stamps
    // are of now.
    EXPECT_LT(std::abs(ToSeconds(NowUtc() - last)), 5.0) << codec;
    EXPECT_EQ(h.connects, 1);
    EXPECT_EQ(h.losses, 0);
  }
}

TEST(LiveSource, AnRtspServerKilledMidStreamIsReconnectedWhenItComesBack) {
  testing::TempDir dir;
  const std::string log = (dir.path() / "rtsp.log").string();
  const int port = testing::FreeTcpPort();
  auto server = RtspServer(port, "h264", log);
  auto o = Options(port);
  o.url = RtspUrl(port);
  o.open_timeout_s = 5;
  LiveSource source(o);
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(source.Next()) << source.health().last_error;
  server->Kill();
  auto restart = std::async(std::launch::async, [&] {
    std::this_thread::sleep_for(std::chrono::seconds(3));
    server = RtspServer(port, "h264", log);
    return Steady::now();
  });
  const auto f = NextAfterALoss(source);
  const auto back = restart.get();
  ASSERT_TRUE(f) << source.health().last_error;
  const double recovery_s = Since(back);
  std::printf("RTSP: delivering again %.2f s after the server came back\n", recovery_s);
  EXPECT_LT(recovery_s, 10.0);  // the promise
  EXPECT_EQ(f->index, source.health().frames - 1);
  EXPECT_EQ(source.health().connects, 2);
  EXPECT_EQ(source.health().losses, 1);
}

// Two live cameras in the pipeline as the service runs them (frames
// dropped rather than waited for, the merge not waiting long for a silent
// camera): one camera's server is killed for 4 s; the other's frames keep
// being tracked meanwhile, the lost one delivers again when its server is
// back, and a stop ends everything.
TEST(LiveSource, InThePipelineALostCameraNeverStopsTheOther) {
  testing::TempDir dir;
  const site::Site site = site::LoadSite(testing::RepoPath("config/kokc_17r.toml"));
  const camera::Pinhole master = plan::MakeNominalCamera(site, "master");
  const camera::Pinhole remote = plan::MakeNominalCamera(site, "remote");
  const camera::ImageSize image = plan::NominalImageSize(site, "master");
  const std::vector<int> ports = {testing::FreeTcpPort(), testing::FreeTcpPort()};
  std::vector<std::unique_ptr<ChildProcess>> servers;
  const auto log = [&](int i) { return (dir.path() / ("server" + std::to_string(i))).string(); };
  for (int i = 0; i < 2; ++i)
    servers.push_back(MjpegServer(ports[i], log(i), Moving(image.width, image.height)));
  std::vector<pipeline::CameraStream> streams(2);
  std::vector<LiveSource*> sources;
  for (int i = 0; i < 2; ++i) {
    streams[i].name = i == 0 ? "master" : "remote";
    streams[i].camera = i == 0 ? &master : &remote;
    auto o = Options(ports[i], image.width, image.height);
    o.name = streams[i].name;
    auto src = std::make_unique<LiveSource>(o);
    sources.push_back(src.get());
    streams[i].source = std::move(src);
  }
  pipeline::PipelineOptions po;
  po.frame_policy = pipeline::OverflowPolicy::kDropOldest;
  po.max_merge_wait = std::chrono::milliseconds(200);
  po.keep_run_history = false;
  pipeline::Pipeline p(std::move(streams), po, nullptr);
  p.Start();
  ASSERT_GE(WaitFor(
                [&] {
                  const auto pr = p.progress();
                  return pr.frames_read[0] > 15 && pr.frames_read[1] > 15;
                },
                15),
            0);
  servers[1]->Kill();
  ASSERT_GE(WaitFor([&] { return sources[1]->health().losses >= 1; }, 10), 0);
  const auto during = p.progress();
  std::this_thread::sleep_for(std::chrono::seconds(4));
  const auto after = p.progress();
  // 4 s at 15 fps: the master went on (at least half its frames arrived);
  // the remote was down.
  EXPECT_GT(after.frames_read[0] - during.frames_read[0], 30);
  EXPECT_LE(after.frames_read[1] - during.frames_read[1], 2);
  servers[1] = MjpegServer(ports[1], log(1), Moving(image.width, image.height));
  EXPECT_GE(WaitFor([&] { return p.progress().frames_read[1] > after.frames_read[1] + 15; }, 15),
            0);
  p.RequestStop();
  const auto r = p.Wait();
  EXPECT_TRUE(r.ok());
  EXPECT_EQ(sources[0]->health().losses, 0);
  EXPECT_EQ(sources[1]->health().connects, 2);
  // Nothing kept for the run: the service's memory stays flat.
  for (const auto& t : r.tracks) EXPECT_TRUE(t.obs.empty()) << t.camera;
  for (const auto& c : r.cameras) EXPECT_GT(c.tracker.frames, 30) << c.name;
}

TEST(LiveSource, CredentialsNeverAppearAndBadOptionsNameTheField) {
  EXPECT_EQ(RedactUrl("rtsp://admin:s3cret@10.0.0.5:554/axis-media/media.amp"),
            "rtsp://admin:***@10.0.0.5:554/axis-media/media.amp");
  EXPECT_EQ(RedactUrl("http://10.0.0.5/video.cgi"), "http://10.0.0.5/video.cgi");
  EXPECT_EQ(RedactUrl("http://user@10.0.0.5/a@b"), "http://user@10.0.0.5/a@b");
  EXPECT_EQ(RedactUrl("http://u:p@h/x?y=@z"), "http://u:***@h/x?y=@z");
  EXPECT_EQ(RedactUrl("rtsp://a:b@h"), "rtsp://a:***@h");
  LiveSourceOptions o = Options(1);
  o.url = "rtsp://admin:s3cret@127.0.0.1:1/x";
  EXPECT_EQ(LiveSource(o).description().find("s3cret"), std::string::npos);
  for (auto edit : std::vector<std::function<void(LiveSourceOptions&)>>{
           [](auto& x) { x.url.clear(); },
           [](auto& x) {
             x.size = {0, 0};
           },
           [](auto& x) { x.stall_after_s = 0; }, [](auto& x) { x.backoff_max_s = 0.1; },
           [](auto& x) { x.rtsp_transport = "http"; },
           [](auto& x) { x.frozen_after_s = std::nan(""); }}) {
    LiveSourceOptions bad = Options(1);
    edit(bad);
    EXPECT_FALSE(bad.Validate().empty());
    EXPECT_THROW(LiveSource{bad}, ConfigError);
  }
}

}  // namespace
}  // namespace deptrack::video
