// Golden end-to-end test: a short rendered clip of the default KOKC
// departure, as both cameras record it (MJPEG files with their stamp
// sidecars, a camera clock 0.25 s behind GPS), replayed through the real
// pipeline (file sources → trackers → fusion → writer) with the true
// cameras; the smoothed track is checked against the exact trajectory.
// Then the broken inputs users will hand it: a missing sidecar, an empty
// file, garbage, a truncated recording, a video of the wrong size.
#include "deptrack/pipeline/replay.hpp"

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <vector>

#include "deptrack/core/error.hpp"
#include "deptrack/core/hash.hpp"
#include "deptrack/pipeline/computation.hpp"
#include "deptrack/service/config.hpp"
#include "deptrack/sim/render.hpp"
#include "deptrack/sim/scenario.hpp"
#include "support/clip.hpp"
#include "support/support.hpp"

namespace deptrack::pipeline {
namespace {

namespace fs = std::filesystem;
constexpr double kClockOffsetS = 0.25;
constexpr double kClipSeconds = 8.0;

struct Clip : testing::DepartureClip {
  Clip() : DepartureClip(kClipSeconds, kClockOffsetS) {}

  ReplayOptions Options(const std::string& out = "") const {
    ReplayOptions o;
    for (size_t i = 0; i < cals.size(); ++i) o.videos.push_back({cals[i].name, videos[i], ""});
    o.out_dir = out;
    return o;
  }
};

const Clip& TheClip() {
  static const Clip clip;
  return clip;
}

TEST(Replay, GoldenClipSmoothedTrackFollowsTheTruth) {
  const Clip& c = TheClip();
  ASSERT_GT(c.t_start, 0);
  const std::string out = (c.dir.path() / "out").string();
  const auto r = RunReplay(c.cals, c.site, c.Options(out));
  ASSERT_TRUE(r.pipeline.ok());
  const int frames = static_cast<int>(kClipSeconds * 15);
  for (const auto& cam : r.pipeline.cameras) {
    EXPECT_EQ(cam.frames_read, frames) << cam.name;
    EXPECT_EQ(cam.frame_queue.dropped, 0) << cam.name;
  }
  // Tracked in (nearly) every frame once confirmed.
  for (const auto& t : r.pipeline.tracks) {
    int detected = 0;
    for (const auto& o : t.obs) detected += o.state == io::DetectionState::kDetected;
    EXPECT_GT(detected, frames * 8 / 10) << t.camera;
  }
  ASSERT_GT(r.pipeline.smoothed.size(), static_cast<size_t>(frames));
  double h2 = 0, v2 = 0;
  for (const auto& s : r.pipeline.smoothed) {
    const auto truth = sim::InterpolateState(c.scenario.departure.states, s.t);
    const Eigen::Vector3d e = s.p_enu_m - truth.p_enu_m;
    h2 += e.head<2>().squaredNorm();
    v2 += e.z() * e.z();
  }
  const double n = static_cast<double>(r.pipeline.smoothed.size());
  // Tolerances: the silhouette's centroid is not the aircraft's reference
  // point (≈ 2 m along-track at this range, the same for raw triangulation
  // of the true silhouette centroids); the scatter is well below that.
  EXPECT_LT(std::sqrt(h2 / n), 3.0);
  EXPECT_LT(std::sqrt(v2 / n), 0.5);
  // Everything the user needs is written.
  for (const char* f : {"master_track2d.csv", "remote_track2d.csv", "points.csv", "filtered.csv",
                        "smoothed.csv", "summary.txt"})
    EXPECT_TRUE(fs::exists(fs::path(out) / f)) << f;
  EXPECT_GT(r.raw.summary.points, frames / 2);
  // The clip is one departure, recorded as a folder of its own: the same
  // 3-D tracks, and a metadata file whose hashes are of the files beside it.
  ASSERT_EQ(r.departure_folders.size(), 1u);
  EXPECT_EQ(r.pipeline.departures, 1);
  const fs::path dep(r.departure_folders.front());
  EXPECT_EQ(dep.parent_path(), fs::path(out) / "departures");
  for (const char* f : {"smoothed.csv", "filtered.csv"})
    EXPECT_EQ(testing::ReadFile((dep / f).string()),
              testing::ReadFile((fs::path(out) / f).string()))
        << f;
  const auto meta = nlohmann::json::parse(testing::ReadFile((dep / "departure.json").string()));
  EXPECT_EQ(meta["format"], "deptrack-departure/1");
  EXPECT_EQ(meta["number"], 1);
  // The clip ends while the aircraft is in view.
  EXPECT_EQ(meta["end"], "stream-ended");
  EXPECT_EQ(meta["complete"], false);
  EXPECT_EQ(meta["states"]["smoothed"], r.pipeline.smoothed.size());
  EXPECT_EQ(meta["calibrations"].size(), 2u);
  // No camera lost a picture: its longest gap is one frame period (the
  // clip's rate), up to the stamps' rounding.
  ASSERT_EQ(meta["cameras"].size(), 2u);
  for (const auto& cam : meta["cameras"])
    EXPECT_NEAR(cam["longest_gap_s"].get<double>(), 1.0 / 15, 0.002) << cam.dump();
  // The synchronisation check: the clip's cameras are in step (their
  // clock offsets are the calibrations'), and the check finds them so.
  ASSERT_EQ(meta["synchronisation"].size(), 1u) << meta.dump(2);
  const auto& sync = meta["synchronisation"][0];
  EXPECT_EQ(sync["camera"], "remote");
  EXPECT_EQ(sync["against"], "master");
  ASSERT_TRUE(sync["estimated"].get<bool>()) << sync.dump();
  EXPECT_LE(std::abs(sync["offset_s"].get<double>()),
            std::max(0.005, 3 * sync["sigma_s"].get<double>()))
      << sync.dump();
  EXPECT_FALSE(sync["beyond_frame_period"].get<bool>());
  ASSERT_EQ(meta["files"].size(), 7u);  // the track products, site.toml, configuration.toml
  // The computation it was made with, whole, to replay it with.
  EXPECT_EQ(meta["configuration"], "configuration.toml");
  EXPECT_EQ(ComputationToml(LoadComputation((dep / "configuration.toml").string())),
            ComputationToml(Computation{}));
  for (const auto& f : meta["files"]) {
    const std::string path = (dep / f["name"].get<std::string>()).string();
    EXPECT_EQ(f["sha256"], hash::Sha256HexOfFile(path)) << path;
    EXPECT_EQ(f["bytes"], fs::file_size(path)) << path;
  }
  // The aircraft's size from its boxes, the basis of the centroid-offset
  // σ: the scenario's aircraft over 0.9 (its span and length as the boxes
  // see them), within the boxes' margin.
  const sim::AircraftType& type = c.scenario.departure_aircraft;
  const double size = std::max(type.length_m, type.span_m);
  ASSERT_GT(r.pipeline.smoothed.back().size_m, 0.0);
  EXPECT_GT(r.pipeline.smoothed.back().size_m, 0.9 * size);
  EXPECT_LT(r.pipeline.smoothed.back().size_m, 1.35 * size);
  EXPECT_GT(r.raw.measured_size_m, 0.9 * size);
  EXPECT_LT(r.raw.measured_size_m, 1.35 * size);
}

// The departure folders' kept computation, read back by the writer's
// counterpart: every key of every table, also the ones not at their
// defaults, and a value out of range refused before anything runs.
TEST(Replay, TheComputationAFolderKeepsReadsBackAsTheSameComputation) {
  Computation c;
  c.fusion.accel_psd = 2.5;
  c.association.window = 14;
  c.tracker.frame_gap = 3;
  c.departure.end_after_s = 4.0;
  c.sigma.aircraft_type = "737";
  c.triangulation.apply_clock_offsets = false;
  c.plane = video::Plane::kRed;
  const std::string text = ComputationToml(c);
  testing::TempDir dir;
  const std::string path = dir.Write("configuration.toml", text);
  const Computation back = LoadComputation(path);
  EXPECT_EQ(ComputationToml(back), text);
  EXPECT_EQ(back.fusion.accel_psd, 2.5);
  EXPECT_EQ(back.association.window, 14);
  EXPECT_EQ(back.tracker.frame_gap, 3);
  EXPECT_EQ(back.departure.end_after_s, 4.0);
  EXPECT_EQ(back.sigma.aircraft_type, "737");
  EXPECT_FALSE(back.triangulation.apply_clock_offsets);
  EXPECT_EQ(back.plane, video::Plane::kRed);
  // A command line's options replace the file's keys, and only those.
  const Computation over =
      LoadComputation(path, toml::table{{"fusion", toml::table{{"gate_chi2", 9.0}}},
                                        {"sigma", toml::table{{"aircraft_type", "unknown"}}}});
  EXPECT_EQ(over.fusion.gate_chi2, 9.0);
  EXPECT_EQ(over.fusion.accel_psd, 2.5);
  EXPECT_EQ(over.sigma.aircraft_type, "unknown");
  // Errors name the file, the line and the key.
  const auto error_of = [&](const std::string& body) {
    const std::string bad = dir.Write("bad.toml", body);
    try {
      LoadComputation(bad, {}, service::ServiceTables());
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(error_of("[fusion]\naccel_psd = 1\ngate_chi2 = 0\n")
                .find("bad.toml:3:13: [fusion]: key 'gate_chi2' must be > 0"),
            std::string::npos);
  EXPECT_NE(error_of("[departure]\npreroll_s = -1\n").find("key 'preroll_s' must be >= 0"),
            std::string::npos);
  EXPECT_NE(error_of("[fusoin]\n").find("unknown table 'fusoin'"), std::string::npos);
  // A service configuration's own tables are passed over.
  EXPECT_EQ(error_of("[service]\nsite = \"x\"\n[[camera]]\nname = \"a\"\n"), "accepted");
  c.fusion.gate_chi2 = -1;
  EXPECT_THROW(ComputationToml(c), ConfigError);
}

struct SmoothedSink final : Sink {
  void OnObservation(int, const io::Observation2d&) override {}
  void OnState(const fusion::FusedState&) override {}
  void OnDeparture(const DepartureSession& d) override {
    smoothed.insert(smoothed.end(), d.smoothed.begin(), d.smoothed.end());
  }
  std::vector<fusion::FusedState> smoothed;
};

// One pipeline, one computation: the same videos delivered as live cameras
// deliver them (paced to their stamps, the live flow: frames dropped when a
// tracker is behind, a silent camera waited for only so long, nothing kept
// but the departures) give replay's states within a tenth of their σ. The
// flow's queue and wait are widened so that a slow or loaded machine drops
// nothing (the test would otherwise measure the machine); what is compared
// is what is computed.
TEST(Replay, TheLiveFlowOfTheSameVideosGivesReplaysStatesWithinATenthOfTheirSigma) {
  const Clip& c = TheClip();
  const auto replay = RunReplay(c.cals, c.site, c.Options());
  ASSERT_TRUE(replay.pipeline.ok());
  ASSERT_GT(replay.pipeline.smoothed.size(), 60u);

  Computation comp;
  comp.frame_queue_capacity = 512;
  comp.max_merge_wait = std::chrono::milliseconds(5000);
  std::vector<std::unique_ptr<video::FrameSource>> sources;
  for (const auto& v : c.videos) sources.push_back(video::OpenVideoFile(v, {comp.plane, ""}));
  PipelineSetup setup = SetUpPipeline(comp, c.cals, c.site, std::move(sources), Flow::kLive);
  EXPECT_EQ(setup.options.frame_policy, OverflowPolicy::kDropOldest);
  EXPECT_TRUE(setup.options.live);
  EXPECT_FALSE(setup.options.keep_run_history);
  ASSERT_NE(setup.options.fusion.systematic, nullptr);  // the σ model, as replay's
  setup.options.realtime = true;
  SmoothedSink sink;
  const PipelineResult live = RunPipeline(std::move(setup.streams), setup.options, &sink);
  ASSERT_TRUE(live.ok());
  for (const auto& cam : live.cameras) {
    ASSERT_EQ(cam.frame_queue.dropped, 0) << cam.name;
    ASSERT_EQ(cam.late_observations, 0) << cam.name;
  }
  std::map<TimeNs, const fusion::FusedState*> by_t;
  for (const auto& s : sink.smoothed) by_t[s.t] = &s;
  int matched = 0;
  double worst = 0;
  for (const auto& r : replay.pipeline.smoothed) {
    const auto it = by_t.find(r.t);
    if (it == by_t.end()) continue;
    ++matched;
    for (int k = 0; k < 3; ++k) {
      const double sigma = std::sqrt(r.p_cov_m2(k, k));
      worst = std::max(worst, std::abs(it->second->p_enu_m(k) - r.p_enu_m(k)) / sigma);
      EXPECT_NEAR(std::sqrt(it->second->p_cov_m2(k, k)), sigma, 0.1 * sigma);
    }
  }
  EXPECT_EQ(matched, static_cast<int>(replay.pipeline.smoothed.size()));
  EXPECT_EQ(sink.smoothed.size(), replay.pipeline.smoothed.size());
  EXPECT_LE(worst, 0.1);
}

// A copy of the master clip (and, unless told otherwise, its sidecar) in a
// fresh place, to break.
std::string CopyMaster(const testing::TempDir& dir, bool with_stamps = true) {
  const Clip& c = TheClip();
  const std::string path = (dir.path() / "master.avi").string();
  fs::copy_file(c.videos[0], path);
  if (with_stamps) fs::copy_file(c.videos[0] + ".stamps.csv", path + ".stamps.csv");
  return path;
}

ReplayOptions WithMaster(const std::string& master_path) {
  auto o = TheClip().Options();
  o.videos[0].path = master_path;
  return o;
}

void ExpectInputError(const ReplayOptions& o, const std::string& needle) {
  try {
    RunReplay(TheClip().cals, TheClip().site, o);
    ADD_FAILURE() << "no InputError; expected one saying '" << needle << "'";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

TEST(Replay, AMissingSidecarIsAClearError) {
  testing::TempDir dir;
  ExpectInputError(WithMaster(CopyMaster(dir, false)), "timestamp sidecar");
}

TEST(Replay, AnEmptyOrGarbageVideoIsAClearError) {
  testing::TempDir dir;
  const std::string path = CopyMaster(dir);
  std::ofstream(path, std::ios::trunc).close();
  ExpectInputError(WithMaster(path), "empty");
  std::ofstream(path, std::ios::trunc) << std::string(50000, 'x');
  ExpectInputError(WithMaster(path), "master.avi");
  ExpectInputError(WithMaster((dir.path() / "nothing.avi").string()), "not found");
}

TEST(Replay, ATruncatedRecordingKeepsWhatWasTrackedAndSaysSo) {
  testing::TempDir dir;
  const std::string path = CopyMaster(dir);
  fs::resize_file(path, fs::file_size(path) / 2);
  const std::string out = (dir.path() / "out").string();
  auto o = WithMaster(path);
  o.out_dir = out;
  const auto r = RunReplay(TheClip().cals, TheClip().site, o);
  EXPECT_FALSE(r.pipeline.ok());
  EXPECT_NE(r.pipeline.cameras[0].error.find("truncated"), std::string::npos)
      << r.pipeline.cameras[0].error;
  EXPECT_LT(r.pipeline.cameras[0].frames_read, static_cast<int>(kClipSeconds * 15));
  EXPECT_GT(r.pipeline.tracks[0].obs.size(), 10u);  // the first half was tracked
  EXPECT_TRUE(r.pipeline.cameras[1].error.empty());
  EXPECT_TRUE(fs::exists(fs::path(out) / "master_track2d.csv"));
  EXPECT_TRUE(fs::exists(fs::path(out) / "smoothed.csv"));

  // The command says so with the data-error exit code, after writing.
  const Clip& c = TheClip();
  const std::string cli_out = (dir.path() / "cli").string();
  const std::string cmd =
      std::string(DEPTRACK_BINARY) + " replay --no-progress --site " +
      testing::RepoPath("config/kokc_17r.toml") + " --calib " + (dir.path() / "m.toml").string() +
      " --calib " + (dir.path() / "r.toml").string() + " --video master=" + path +
      " --video remote=" + c.videos[1] + " --out " + cli_out + " > /dev/null 2>&1";
  camera::SaveCalibration((dir.path() / "m.toml").string(), c.cals[0]);
  camera::SaveCalibration((dir.path() / "r.toml").string(), c.cals[1]);
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 65);
  EXPECT_TRUE(fs::exists(fs::path(cli_out) / "remote_track2d.csv"));
}

// kill -9 at durable-write steps of `deptrack replay` (the hook in
// core/files.hpp). The departure's folder is written first, as the
// departure ends: killed before its rename there is no folder under
// departures/ (only a dot-named temporary, which the next run removes),
// after it the folder is complete. Then the run's files: each under its
// final name is the previous run's file or the new complete one, never a
// part; the rest are dot-named temporaries. The complete run is the
// reference.
TEST(Replay, AKillDuringTheWritesLeavesOnlyCompleteFilesAndFolders) {
  testing::TempDir dir;
  const Clip& c = TheClip();
  camera::SaveCalibration((dir.path() / "m.toml").string(), c.cals[0]);
  camera::SaveCalibration((dir.path() / "r.toml").string(), c.cals[1]);
  const std::string out = (dir.path() / "out").string();
  const fs::path departures = fs::path(out) / "departures";
  const auto run = [&](int kill_at) {
    const std::string cmd =
        "DEPTRACK_FAULT_KILL_AT=" + std::to_string(kill_at) + " exec " + DEPTRACK_BINARY +
        " replay --no-progress --site " + testing::RepoPath("config/kokc_17r.toml") + " --calib " +
        (dir.path() / "m.toml").string() + " --calib " + (dir.path() / "r.toml").string() +
        " --video master=" + c.videos[0] + " --video remote=" + c.videos[1] + " --out " + out +
        " > /dev/null 2>&1";
    return std::system(cmd.c_str());
  };
  // What is in departures/: finished folders, and dot-named temporaries.
  const auto listing = [&] {
    std::pair<std::vector<std::string>, int> l{{}, 0};
    if (!fs::exists(departures)) return l;
    for (const auto& e : fs::directory_iterator(departures)) {
      const std::string name = e.path().filename().string();
      if (name.front() == '.')
        ++l.second;
      else
        l.first.push_back(name);
    }
    return l;
  };
  const std::vector<std::string> names = {"master_track2d.csv", "remote_track2d.csv", "points.csv",
                                          "filtered.csv",       "smoothed.csv",       "site.toml",
                                          "configuration.toml", "departure.json"};
  ASSERT_EQ(run(0), 0);
  const auto [finished, partial] = listing();
  ASSERT_EQ(finished.size(), 1u);
  EXPECT_EQ(partial, 0);
  const fs::path folder = departures / finished.front();
  std::map<std::string, std::string> departure;
  for (const auto& n : names) departure[n] = testing::ReadFile((folder / n).string());
  // The folder: created (1), eight files of six steps each, synced, renamed,
  // parent synced.
  const int folder_steps = 1 + 6 * static_cast<int>(names.size()) + 3;
  std::vector<int> folder_kills = {folder_steps - 2, folder_steps - 1};
#ifndef __SANITIZE_ADDRESS__
  folder_kills.insert(folder_kills.end(), {1, 2, 9, folder_steps});
#endif
  for (const int k : folder_kills) {
    fs::remove_all(departures);
    const int status = run(k);
    ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << "step " << k;
    const auto [done, temporaries] = listing();
    if (k < folder_steps - 1) {
      EXPECT_TRUE(done.empty()) << "step " << k;
      EXPECT_EQ(temporaries, 1) << "step " << k;
    } else {
      ASSERT_EQ(done.size(), 1u) << "step " << k;
      EXPECT_EQ(temporaries, 0) << "step " << k;
      for (const auto& n : names) {
        if (n == "departure.json") continue;  // holds the time it was written
        EXPECT_EQ(testing::ReadFile((departures / done.front() / n).string()), departure[n])
            << n << " after a kill at step " << k;
      }
    }
  }
  // The next run removes what a cut-off write left and writes the folder.
  fs::remove_all(departures);
  ASSERT_TRUE(WIFSIGNALED(run(folder_steps / 2)));
  ASSERT_EQ(listing().second, 1);
  ASSERT_EQ(run(0), 0);
  EXPECT_EQ(listing().first.size(), 1u);
  EXPECT_EQ(listing().second, 0);

  const std::vector<std::string> run_files = {"master_track2d.csv", "remote_track2d.csv",
                                              "points.csv",         "filtered.csv",
                                              "smoothed.csv",       "summary.txt"};
  std::map<std::string, std::string> complete;
  for (const auto& n : run_files) complete[n] = testing::ReadFile((fs::path(out) / n).string());
  const std::string previous = "a previous run's file\n";
  // Six steps per file: created, half written, written, synced, renamed,
  // folder synced. Every step of the first file, then the steps on either
  // side of each later file's rename (each run replays the whole clip, so
  // not all 36; fewer still under the sanitizers, which are slower).
  const int steps = 6 * static_cast<int>(run_files.size());
  std::vector<int> kill_points = {1, 2, 3, 4, 5, 6};
#ifndef __SANITIZE_ADDRESS__
  for (int i = 1; i < static_cast<int>(run_files.size()); ++i) {
    kill_points.push_back(6 * i + 4);
    kill_points.push_back(6 * i + 5);
  }
#endif
  kill_points.push_back(steps);
  for (const int k : kill_points) {
    fs::remove_all(departures);
    for (const auto& n : run_files) std::ofstream((fs::path(out) / n).string()) << previous;
    const int status = run(folder_steps + k);
    ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << "step " << k;
    int renamed = 0;
    for (const auto& n : run_files) {
      const std::string now = testing::ReadFile((fs::path(out) / n).string());
      if (now == previous) continue;
      ++renamed;
      if (n == "summary.txt") {  // holds wall-clock times: complete when it ends with them
        EXPECT_NE(now.find("frames/s over all cameras\n"), std::string::npos) << now;
      } else {
        EXPECT_EQ(now, complete[n]) << n << " after a kill at step " << k;
      }
    }
    // Files are renamed at steps 5, 11, 17, ...: exactly those before k.
    EXPECT_EQ(renamed, (k + 1) / 6) << "step " << k;
    for (const auto& e : fs::directory_iterator(out)) {
      const std::string name = e.path().filename().string();
      EXPECT_TRUE(complete.count(name) || name == "departures" || name.front() == '.') << name;
    }
  }
  fs::remove_all(departures);
  EXPECT_EQ(run(folder_steps + steps + 1), 0);
}

TEST(Replay, AVideoOfAnotherSizeThanItsCalibrationIsRefused) {
  auto cals = TheClip().cals;
  cals[0].image = {320, 240};
  try {
    RunReplay(cals, TheClip().site, TheClip().Options());
    ADD_FAILURE() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("calibrated for 320x240"), std::string::npos) << e.what();
  }
}

TEST(Replay, AVideoWithoutACalibrationOrOnlyOneCameraIsAConfigError) {
  auto o = TheClip().Options();
  o.videos[1].camera = "side";
  EXPECT_THROW(RunReplay(TheClip().cals, TheClip().site, o), ConfigError);
  o.videos.pop_back();
  EXPECT_THROW(RunReplay(TheClip().cals, TheClip().site, o), ConfigError);
}

}  // namespace
}  // namespace deptrack::pipeline
