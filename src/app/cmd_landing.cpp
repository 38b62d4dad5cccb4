// `deptrack landing-sim`: the NASA report's landing scenario, its seven
// runway-relative position algorithms scored over a Monte Carlo of
// approaches in the form of the report's Tables 4.2–6.3 and 7.2.
#include <fmt/core.h>

#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "app/command.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/landing/config.hpp"
#include "deptrack/landing/evaluate.hpp"

namespace deptrack::app {
namespace {

struct Options {
  std::string config = std::string(DEPTRACK_SOURCE_DIR) + "/config/landing.toml";
  std::string algorithm = "all";
  int runs = 100;
  std::uint64_t seed = 1;
  int threads = 0;
  std::optional<double> pixel_sigma;
  std::optional<double> missing;
  std::optional<double> w2;
  bool iterated = false;
  std::string json, track;
};

// "1"…"7" or "I"…"VII".
std::optional<landing::Algorithm> ParseAlgorithm(const std::string& s) {
  static const char* const kRoman[] = {"I", "II", "III", "IV", "V", "VI", "VII"};
  for (int i = 0; i < 7; ++i) {
    if (s == std::to_string(i + 1) || s == kRoman[i]) return static_cast<landing::Algorithm>(i + 1);
  }
  return std::nullopt;
}

std::string TrackCsv(const landing::RunResult& r) {
  std::string out =
      "t_s,true_along_ft,true_cross_ft,true_height_ft,along_ft,cross_ft,height_ft,sigma_along_ft,"
      "sigma_cross_ft,sigma_height_ft,v_along_fps,v_cross_fps,sink_fps,image_lights,model_lights,"
      "image_used,note\n";
  for (size_t i = 0; i < r.track.size(); ++i) {
    const landing::Estimate& e = r.track[i];
    const landing::TrueState& t = r.truth[i];
    std::string note = e.note;
    for (char& c : note)
      if (c == ',' || c == '"' || c == '\n') c = ' ';
    out += fmt::format(
        "{:.2f},{:.3f},{:.3f},{:.3f},{:.3f},{:.3f},{:.3f},{:.4f},{:.4f},{:.4f},{:.3f},"
        "{:.3f},{:.3f},{},{},{},{}\n",
        e.t_s, t.pos.x(), t.pos.y(), t.height_ft(), e.pos.x(), e.pos.y(), -e.pos.z(),
        std::sqrt(e.pos_cov(0, 0)), std::sqrt(e.pos_cov(1, 1)), std::sqrt(e.pos_cov(2, 2)),
        e.vel.x(), e.vel.y(), -e.vel.z(), e.image_lights, e.model_lights, e.image_used ? 1 : 0,
        note);
  }
  return out;
}

const bool kRegistered = RegisterCommand(
    "landing-sim",
    "The NASA report's landing aid: seven runway-relative position algorithms from images of the "
    "airport lights, scored at the CAT I/II/III decision heights",
    [](CLI::App& sub) {
      auto o = std::make_shared<Options>();
      sub.add_option("--config", o->config, "Landing scenario (TOML)")->capture_default_str();
      sub.add_option("--algorithm", o->algorithm, "1…7 (or I…VII), or all")->capture_default_str();
      sub.add_option("--runs", o->runs, "Approaches in the Monte Carlo")
          ->capture_default_str()
          ->check(CLI::Range(1, 100000));
      sub.add_option("--seed", o->seed, "Seed of the first approach")->capture_default_str();
      sub.add_option("--threads", o->threads, "Worker threads (0: one per core)")
          ->check(CLI::Range(0, 256));
      sub.add_option("--pixel-sigma", o->pixel_sigma,
                     "Gaussian pixel noise on each light, px (overrides sensors.pixel_sigma_px)")
          ->check(CLI::Range(0.0, 50.0));
      sub.add_option("--missing", o->missing,
                     "Fraction of lights not detected (overrides sensors.missing_fraction)")
          ->check(CLI::Range(0.0, 0.95));
      sub.add_option("--w2", o->w2, "Algorithms I and II: weight of the far envelope end (0 or 1)")
          ->check(CLI::Range(0.0, 1.0));
      sub.add_flag("--iterated", o->iterated, "Algorithms V–VII: iterated EKF updates");
      sub.add_option("--json", o->json, "Also write the summaries to this JSON file");
      sub.add_option("--track", o->track,
                     "Write the first approach's per-frame estimates to this CSV (one algorithm)");
      return [o] {
        std::vector<std::pair<landing::Algorithm, double>> plan;  // algorithm, w2
        std::vector<bool> iterated;
        if (o->algorithm == "all") {
          for (double w2 : {0.0, 1.0}) plan.push_back({landing::Algorithm::kI, w2});
          for (double w2 : {0.0, 1.0}) plan.push_back({landing::Algorithm::kII, w2});
          for (int a = 3; a <= 7; ++a) plan.push_back({static_cast<landing::Algorithm>(a), 0.0});
          iterated.assign(plan.size(), o->iterated);
          if (!o->iterated) {
            plan.push_back({landing::Algorithm::kVII, 0.0});
            iterated.push_back(true);
          }
        } else {
          const std::optional<landing::Algorithm> a = ParseAlgorithm(o->algorithm);
          if (!a) {
            throw ConfigError(
                fmt::format("--algorithm '{}': expected 1…7, I…VII or all", o->algorithm));
          }
          plan.push_back({*a, o->w2.value_or(-1.0)});
          iterated.push_back(o->iterated);
        }
        if (!o->track.empty() && plan.size() != 1) {
          throw ConfigError("--track needs a single --algorithm");
        }
        std::vector<files::NamedPath> outs;
        if (!o->json.empty()) outs.push_back({"--json", o->json});
        if (!o->track.empty()) outs.push_back({"--track", o->track});
        files::RefuseOutputsOverInputs({{"--config", o->config}}, outs);
        for (const files::NamedPath& p : outs)
          files::EnsureWritableDirectory(files::ParentDirectory(p.path), p.role);
        landing::Scenario base = landing::LoadScenario(o->config);
        if (o->pixel_sigma) base.sensors.pixel_sigma_px = *o->pixel_sigma;
        if (o->missing) base.sensors.missing_fraction = *o->missing;
        landing::ValidateScenario(base, "command line");
        const std::vector<landing::Light> layout = landing::BuildLayout(base.lighting);
        landing::ValidateLayout(layout, o->config);
        const int threads =
            o->threads > 0 ? o->threads
                           : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
        fmt::print(
            "Landing scenario {}: {} lights; approach from {:g} ft at {:g} ft height, {:g} ft/s, "
            "{:g} Hz; pixel noise {:g} px{}, {:.0f}% of lights missing\n\n",
            o->config, layout.size(), base.approach.start_along_ft, base.approach.start_height_ft,
            base.approach.speed_fps, base.approach.frame_rate_hz, base.sensors.pixel_sigma_px,
            base.sensors.quantise ? " plus quantisation" : "",
            100.0 * base.sensors.missing_fraction);
        std::vector<landing::Summary> all;
        for (size_t i = 0; i < plan.size(); ++i) {
          landing::Scenario s = base;
          if (plan[i].second >= 0) s.estimator.w2 = plan[i].second;
          s.estimator.iterated = iterated[i];
          if (!o->track.empty()) {
            const landing::RunResult r = landing::RunApproach(plan[i].first, s, o->seed, true);
            files::WriteFileAtomically(o->track, TrackCsv(r));
            fmt::print("Per-frame estimates of approach {} written to {}\n", o->seed, o->track);
          }
          landing::Summary m = landing::MonteCarlo(plan[i].first, s, o->runs, o->seed, threads);
          fmt::print("{}\n", landing::FormatSummary(m, s));
          all.push_back(m);
        }
        fmt::print("{}", landing::FormatCategoryTable(all));
        if (!o->json.empty()) {
          files::WriteFileAtomically(o->json, landing::SummaryJson(all, base));
          fmt::print("\nSummary written to {}\n", o->json);
        }
        return kExitOk;
      };
    });

}  // namespace
}  // namespace deptrack::app
