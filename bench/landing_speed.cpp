// The landing-aid algorithms' cost per image (Google Benchmark): one
// estimator step on the report's scenario, each algorithm, at the frames of
// an approach (several hundred lights in view), and the pieces it is made
// of (image synthesis, the predicted image with Jacobians, the features'
// covariance).
#include <benchmark/benchmark.h>

#include "deptrack/landing/estimators.hpp"
#include "deptrack/landing/evaluate.hpp"
#include "deptrack/landing/model.hpp"
#include "deptrack/landing/simulate.hpp"

namespace {

using namespace deptrack::landing;

const Approach& TheApproach() {
  static const Approach a = SimulateApproach(ApproachOptions{}, SensorOptions{},
                                             BuildLayout(LightingOptions{}), CameraIntrinsics{}, 1);
  return a;
}

void BM_Step(benchmark::State& state) {
  const Algorithm alg = static_cast<Algorithm>(state.range(0));
  const bool iterated = state.range(1) != 0;
  const std::vector<Light> layout = BuildLayout(LightingOptions{});
  const Approach& ap = TheApproach();
  EstimatorOptions o;
  o.iterated = iterated;
  InitialGuess init;
  init.pos = ap.frames[0].truth->pos;
  init.vel = ap.frames[0].truth->vel;
  init.theta = ap.frames[0].truth->theta;
  std::unique_ptr<Estimator> est;
  size_t k = ap.frames.size();
  for (auto _ : state) {
    if (k >= ap.frames.size()) {
      state.PauseTiming();
      est = MakeEstimator(alg, layout, CameraIntrinsics{}, o, init);
      k = 0;
      state.ResumeTiming();
    }
    benchmark::DoNotOptimize(est->Step(ap.frames[k++]));
  }
  state.SetLabel(std::string("algorithm ") + AlgorithmName(alg) + (iterated ? " IEKF" : ""));
}
BENCHMARK(BM_Step)
    ->Args({1, 0})
    ->Args({2, 0})
    ->Args({3, 0})
    ->Args({4, 0})
    ->Args({5, 0})
    ->Args({6, 0})
    ->Args({7, 0})
    ->Args({7, 1})
    ->Unit(benchmark::kMicrosecond);

void BM_SynthesiseImage(benchmark::State& state) {
  const std::vector<Light> layout = BuildLayout(LightingOptions{});
  Pose p;
  p.x = TheApproach().frames[150].truth->pos;
  p.theta = TheApproach().frames[150].truth->theta;
  std::uint64_t seed = 1;
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        SynthesiseImage(layout, p, CameraIntrinsics{}, SensorOptions{}, seed++));
  }
}
BENCHMARK(BM_SynthesiseImage)->Unit(benchmark::kMicrosecond);

void BM_PredictImageAndFeatureCovariance(benchmark::State& state) {
  const std::vector<Light> layout = BuildLayout(LightingOptions{});
  Pose p;
  p.x = TheApproach().frames[150].truth->pos;
  p.theta = TheApproach().frames[150].truth->theta;
  for (auto _ : state) {
    const PredictedImage img = PredictImage(layout, p, CameraIntrinsics{});
    benchmark::DoNotOptimize(FeatureCovariance(img.uv, 1.0 / 12.0, 0.0, 0.0));
  }
}
BENCHMARK(BM_PredictImageAndFeatureCovariance)->Unit(benchmark::kMicrosecond);

}  // namespace
