// `deptrack landing-run`: one of the NASA report's runway-relative position
// algorithms run over a real image sequence (a folder of night images of
// the airport lights with frames.csv), the lights found as bright blobs;
// or, with --write-sim, one simulated approach written as such a sequence.
#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "app/checks.hpp"
#include "app/command.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/landing/config.hpp"
#include "deptrack/landing/estimators.hpp"
#include "deptrack/landing/evaluate.hpp"
#include "deptrack/landing/image.hpp"
#include "deptrack/landing/simulate.hpp"

namespace deptrack::app {
namespace {

struct Options {
  std::string dir;
  std::string config = std::string(DEPTRACK_SOURCE_DIR) + "/config/landing.toml";
  std::string algorithm = "V";
  bool iterated = false;
  std::optional<double> w2;
  std::optional<double> threshold;
  std::string out;
  std::string write_sim;
  std::uint64_t seed = 1;
};

// "1"…"7" or "I"…"VII".
std::optional<landing::Algorithm> ParseAlgorithm(const std::string& s) {
  static const char* const kRoman[] = {"I", "II", "III", "IV", "V", "VI", "VII"};
  for (int i = 0; i < 7; ++i) {
    if (s == std::to_string(i + 1) || s == kRoman[i]) return static_cast<landing::Algorithm>(i + 1);
  }
  return std::nullopt;
}

// Where the filter starts: at the first frame's truth plus the scenario's
// start error (as the Monte Carlo does, at zero velocity); without truth at
// the first GPS fix carried back to the first frame at the nominal
// velocity; without GPS at the approach's nominal start.
landing::InitialGuess StartingPoint(const std::vector<landing::Frame>& frames,
                                    const landing::Scenario& s, std::string* how) {
  landing::InitialGuess init;
  const landing::ApproachOptions& a = s.approach;
  const Eigen::Vector3d nominal_vel(a.speed_fps, 0.0, a.sink_fps);
  const landing::Frame& f0 = frames.front();
  if (f0.truth) {
    init.pos = f0.truth->pos + Eigen::Vector3d(s.initial_error_ft(0), s.initial_error_ft(1),
                                               -s.initial_error_ft(2));
    init.vel = Eigen::Vector3d::Zero();
    *how = fmt::format(
        "the first frame's true position off by {:g} ft along, {:g} ft across, {:g} ft in height "
        "([start] keys), at zero velocity",
        s.initial_error_ft(0), s.initial_error_ft(1), s.initial_error_ft(2));
    return init;
  }
  init.vel = nominal_vel;
  for (const landing::Frame& f : frames) {
    if (!f.gps) continue;
    init.pos = *f.gps - nominal_vel * (f.t_s - f0.t_s);
    *how = fmt::format(
        "the first GPS fix (t = {:.2f} s) carried back to t = {:.2f} s at the "
        "nominal velocity",
        f.t_s, f0.t_s);
    return init;
  }
  init.pos = Eigen::Vector3d(a.start_along_ft, a.start_cross_ft, -a.start_height_ft);
  *how = "the approach's nominal start ([approach] start_* keys) at the nominal velocity";
  return init;
}

std::string EstimateCsvHeader() {
  return "t_s,image_lights,model_lights,image_used,along_ft,cross_ft,height_ft,sigma_along_ft,"
         "sigma_cross_ft,sigma_height_ft,v_along_fps,v_cross_fps,sink_fps,true_along_ft,"
         "true_cross_ft,true_height_ft,note\n";
}

std::string EstimateCsvRow(const landing::Estimate& e, const landing::Frame& f) {
  std::string note = e.note;
  for (char& c : note)
    if (c == ',' || c == '"' || c == '\n' || c == '\r') c = ' ';
  const auto sd = [](double v) { return std::sqrt(std::max(0.0, v)); };
  const std::string truth = f.truth ? fmt::format("{:.3f},{:.3f},{:.3f}", f.truth->pos.x(),
                                                  f.truth->pos.y(), f.truth->height_ft())
                                    : std::string(",,");
  return fmt::format(
      "{:.3f},{},{},{},{:.3f},{:.3f},{:.3f},{:.4f},{:.4f},{:.4f},{:.3f},{:.3f},{:.3f},{},{}\n",
      e.t_s, e.image_lights, e.model_lights, e.image_used ? 1 : 0, e.pos.x(), e.pos.y(), -e.pos.z(),
      sd(e.pos_cov(0, 0)), sd(e.pos_cov(1, 1)), sd(e.pos_cov(2, 2)), e.vel.x(), e.vel.y(),
      -e.vel.z(), truth, note);
}

int WriteSimulation(const Options& o, const landing::Scenario& s,
                    const std::vector<landing::Light>& layout) {
  const landing::Approach approach =
      landing::SimulateApproach(s.approach, s.sensors, layout, s.camera, o.seed);
  if (approach.frames.empty())
    throw ConfigError(
        fmt::format("{}: the simulated approach has no frame (start height at or "
                    "below [approach] end_height_ft?)",
                    o.config));
  landing::LightRenderOptions ro;
  ro.seed = o.seed;
  landing::WriteImageSequence(o.write_sim, approach.frames, s.camera, ro);
  size_t lights = 0;
  for (const landing::Frame& f : approach.frames) lights += f.lights.size();
  fmt::print(
      "Simulated approach {} ({}): {} frames of {}×{} px, {} lights in all, from t = 0 to {:.1f} "
      "s, true height {:.1f} to {:.1f} ft\n",
      o.seed, o.config, approach.frames.size(), s.camera.width, s.camera.height, lights,
      approach.frames.back().t_s, approach.frames.front().truth->height_ft(),
      approach.frames.back().truth->height_ft());
  fmt::print("Image sequence written to {} ({} and frame_00000.png …)\n", o.write_sim,
             landing::kSequenceIndexName);
  return kExitOk;
}

int RunSequence(const Options& o, const landing::Scenario& s,
                const std::vector<landing::Light>& layout, landing::Algorithm alg) {
  landing::LightDetectOptions detect;
  if (o.threshold) detect.threshold_gray = *o.threshold;
  const landing::SequenceReadResult seq = landing::ReadImageSequence(o.dir, detect);
  for (const Diagnostic& d : seq.problems) spdlog::warn("{}", d.str());
  if (seq.width != s.camera.width || seq.height != s.camera.height) {
    throw InputError(fmt::format(
        "{}: the images are {}×{} px but the camera of {} is {}×{} px ([camera] width, height); "
        "use a configuration that describes the camera that took them",
        o.dir, seq.width, seq.height, o.config, s.camera.width, s.camera.height));
  }
  size_t lights = 0;
  int with_truth = 0, with_gps = 0;
  for (const landing::Frame& f : seq.frames) {
    lights += f.lights.size();
    with_truth += f.truth.has_value();
    with_gps += f.gps.has_value();
  }
  fmt::print(
      "Image sequence {}: {} frames read ({} line(s) skipped), {} lights detected ({:.1f} per "
      "frame); {} frames with GPS, {} with the true position\n",
      o.dir, seq.frames.size(), seq.problems.size(), lights,
      static_cast<double>(lights) / static_cast<double>(seq.frames.size()), with_gps, with_truth);

  std::string how;
  const landing::InitialGuess init = StartingPoint(seq.frames, s, &how);
  landing::EstimatorOptions eo = landing::FilterOptionsFor(s);
  fmt::print("Algorithm {}{}, starting from {}\n", landing::AlgorithmName(alg),
             eo.iterated && static_cast<int>(alg) >= 5 ? " (iterated EKF)" : "", how);
  std::unique_ptr<landing::Estimator> est = landing::MakeEstimator(alg, layout, s.camera, eo, init);

  std::string csv = EstimateCsvHeader();
  const auto& cats = landing::Categories();
  std::array<bool, 4> done{};
  std::array<std::optional<std::string>, 4> scored;
  int without_update = 0;
  fmt::print("  {:>8} {:>6} {:>10} {:>9} {:>9} {:>8}  {}\n", "t s", "lights", "along ft",
             "cross ft", "height ft", "σh ft", "");
  for (size_t k = 0; k < seq.frames.size(); ++k) {
    const landing::Frame& f = seq.frames[k];
    const landing::Estimate e = est->Step(f);
    if (!e.image_used) ++without_update;
    if (!o.out.empty()) csv += EstimateCsvRow(e, f);
    const bool last = k + 1 == seq.frames.size();
    if (k % 10 == 0 || last) {
      fmt::print("  {:>8.2f} {:>6} {:>10.1f} {:>9.2f} {:>9.2f} {:>8.2f}  {}\n", f.t_s,
                 f.lights.size(), e.pos.x(), e.pos.y(), -e.pos.z(),
                 std::sqrt(std::max(0.0, e.pos_cov(2, 2))), e.note);
    }
    if (!f.truth) continue;
    const double h = f.truth->height_ft();
    for (size_t c = 0; c < cats.size(); ++c) {
      if (done[c]) continue;
      const bool reached = cats[c].decision_height_ft > 0 ? h <= cats[c].decision_height_ft : last;
      if (!reached) continue;
      done[c] = true;
      scored[c] = fmt::format(
          "  {:<11} {:>6}  at true height {:>6.1f} ft: lateral error {:>+8.3f} ft (σ {:.3f}), "
          "vertical error {:>+8.3f} ft (σ {:.3f}){}",
          cats[c].name,
          cats[c].decision_height_ft > 0 ? fmt::format("{:g} ft", cats[c].decision_height_ft)
                                         : std::string("last"),
          h, e.pos.y() - f.truth->pos.y(), std::sqrt(std::max(0.0, e.pos_cov(1, 1))),
          -e.pos.z() - h, std::sqrt(std::max(0.0, e.pos_cov(2, 2))),
          landing::EstimatesHeight(alg) ? "" : " (height from the altimeter)");
    }
  }
  if (without_update > 0) {
    fmt::print("Frames whose image did not update the estimate: {} of {}\n", without_update,
               seq.frames.size());
  }
  if (with_truth > 0) {
    fmt::print("Errors against the true position at each decision height (estimate − truth):\n");
    for (size_t c = 0; c < cats.size(); ++c) {
      if (scored[c]) {
        fmt::print("{}\n", *scored[c]);
      } else {
        fmt::print("  {:<11} not reached by a frame with the true position\n", cats[c].name);
      }
    }
  } else {
    fmt::print("No frame has the true position (true_* columns): errors not scored\n");
  }
  if (!o.out.empty()) {
    files::WriteFileAtomically(o.out, csv);
    fmt::print("Per-frame estimates written to {}\n", o.out);
  }
  return kExitOk;
}

const bool kRegistered = RegisterCommand(
    "landing-run",
    "The NASA report's landing aid on a real image sequence: lights detected as bright blobs, "
    "the runway-relative position estimated by one of its seven algorithms",
    [](CLI::App& sub) {
      auto o = std::make_shared<Options>();
      CLI::Option* dir = sub.add_option(
          "dir", o->dir, "Image sequence folder: frames.csv and one image per frame");
      sub.add_option("--config", o->config, "Landing scenario: lighting, camera, filter (TOML)")
          ->capture_default_str();
      sub.add_option("--algorithm", o->algorithm, "1…7 or I…VII")
          ->capture_default_str()
          ->check(CLI::Validator(
              [](std::string& text) {
                return ParseAlgorithm(text) ? std::string() : "'" + text + "' is not 1…7 or I…VII";
              },
              "1…7 or I…VII"));
      sub.add_flag("--iterated", o->iterated, "Algorithms V–VII: iterated EKF updates");
      sub.add_option("--w2", o->w2, "Algorithms I and II: weight of the far envelope end")
          ->check(checks::Real(0.0, 1.0));
      sub.add_option("--threshold", o->threshold,
                     "Gray level above which a pixel is lit (default: automatic, the background "
                     "plus 6 noise σ)")
          ->check(checks::Real({0.0, 65535.0, true, false}, "gray levels"));
      CLI::Option* out =
          sub.add_option("--out", o->out, "Write the per-frame estimates to this CSV file");
      CLI::Option* sim = sub.add_option(
          "--write-sim", o->write_sim,
          "Instead: simulate one approach of the scenario and write it as an image sequence to "
          "this folder");
      sub.add_option("--seed", o->seed, "--write-sim: the approach's seed")
          ->capture_default_str()
          ->check(checks::Integer(0, 1000000000000LL));
      sim->excludes(dir);
      sim->excludes(out);
      sub.parse_complete_callback([o] {
        if (o->dir.empty() && o->write_sim.empty())
          throw CLI::ValidationError("DIR",
                                     "give the image sequence folder to read, or --write-sim "
                                     "FOLDER to write one");
      });
      return [o] {
        const std::optional<landing::Algorithm> alg = ParseAlgorithm(o->algorithm);
        if (!alg) {
          throw ConfigError(fmt::format("--algorithm '{}': expected 1…7 or I…VII", o->algorithm));
        }
        const std::string index =
            (std::filesystem::path(o->dir) / landing::kSequenceIndexName).string();
        if (!o->write_sim.empty()) {
          files::RefuseOutputsOverInputs(
              {{"--config", o->config}},
              {{"--write-sim",
                (std::filesystem::path(o->write_sim) / landing::kSequenceIndexName).string()}});
        } else if (!o->out.empty()) {
          files::RefuseOutputsOverInputs({{"--config", o->config}, {"frames.csv", index}},
                                         {{"--out", o->out}});
          files::EnsureWritableDirectory(files::ParentDirectory(o->out), "--out");
        }
        landing::Scenario s = landing::LoadScenario(o->config);
        if (o->w2) s.estimator.w2 = *o->w2;
        if (o->iterated) s.estimator.iterated = true;
        landing::ValidateScenario(s, "command line");
        const std::vector<landing::Light> layout = landing::BuildLayout(s.lighting);
        landing::ValidateLayout(layout, o->config);
        if (!o->write_sim.empty()) return WriteSimulation(*o, s, layout);
        return RunSequence(*o, s, layout, *alg);
      };
    });

}  // namespace
}  // namespace deptrack::app
