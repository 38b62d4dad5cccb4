// Cost of the stereo fusion filter: one Add() (predict + EKF update with the
// camera's projection and Jacobian + gate) for the constant-velocity and
// constant-acceleration models, and RTS smoothing per state. Input: the KOKC
// nominal pair watching a simulated 3 % climb-out at 15 Hz, unsynchronised.
#include <benchmark/benchmark.h>

#include <algorithm>

#include "deptrack/fusion/filter.hpp"
#include "deptrack/plan/plan.hpp"
#include "deptrack/sim/flight.hpp"
#include "deptrack/site/site.hpp"

namespace {

namespace fu = deptrack::fusion;

struct Data {
  std::vector<deptrack::camera::Pinhole> cams;
  std::vector<const deptrack::camera::Camera*> ptrs;
  std::vector<std::string> names;
  std::vector<fu::PixelMeasurement> meas;
};

const Data& GetData() {
  static const Data d = [] {
    Data out;
    const auto site =
        deptrack::site::LoadSite(std::string(DEPTRACK_SOURCE_DIR) + "/config/kokc_17r.toml");
    deptrack::sim::DepartureOptions o;
    o.climb_gradient = 0.03;
    o.duration_s = 60;
    const auto states = deptrack::sim::SimulateDeparture(site.Runway(), o);
    for (const auto& c : site.cameras)
      out.cams.push_back(deptrack::plan::MakeNominalCamera(site, c.name));
    for (size_t i = 0; i < site.cameras.size(); ++i) {
      out.ptrs.push_back(&out.cams[i]);
      out.names.push_back(site.cameras[i].name);
      deptrack::sim::ObservationOptions obs;
      obs.rate_hz = 15;
      obs.phase = static_cast<deptrack::TimeNs>(23'000'000 * i);
      obs.seed = 10 + i;
      const auto t = deptrack::sim::ObserveTrack(
          out.cams[i], deptrack::plan::NominalImageSize(site, site.cameras[i].name), states, obs,
          site.cameras[i].name);
      for (const auto& ob : t.obs)
        out.meas.push_back({ob.t, static_cast<int>(i), ob.px, 0.5, ob.frame});
    }
    std::stable_sort(out.meas.begin(), out.meas.end(),
                     [](const auto& a, const auto& b) { return a.t < b.t; });
    return out;
  }();
  return d;
}

void BM_Add(benchmark::State& state, fu::MotionModel model) {
  const Data& d = GetData();
  fu::FilterOptions o;
  o.model = model;
  std::int64_t n = 0;
  for (auto _ : state) {
    state.PauseTiming();
    fu::StereoFilter f(d.ptrs, d.names, o);
    state.ResumeTiming();
    for (const auto& m : d.meas) benchmark::DoNotOptimize(f.Add(m));
    n += static_cast<std::int64_t>(d.meas.size());
  }
  state.SetItemsProcessed(n);
  state.counters["per_add_us"] = benchmark::Counter(
      static_cast<double>(n) * 1e-6, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK_CAPTURE(BM_Add, cv, fu::MotionModel::kConstantVelocity)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Add, ca, fu::MotionModel::kConstantAcceleration)
    ->Unit(benchmark::kMicrosecond);

void BM_Smooth(benchmark::State& state, fu::MotionModel model) {
  const Data& d = GetData();
  fu::FilterOptions o;
  o.model = model;
  fu::StereoFilter f(d.ptrs, d.names, o);
  for (const auto& m : d.meas) f.Add(m);
  const auto n_states = static_cast<std::int64_t>(f.Filtered().size());
  std::int64_t n = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(f.Smoothed());
    n += n_states;
  }
  state.SetItemsProcessed(n);
  state.counters["per_state_us"] = benchmark::Counter(
      static_cast<double>(n) * 1e-6, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK_CAPTURE(BM_Smooth, cv, fu::MotionModel::kConstantVelocity)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Smooth, ca, fu::MotionModel::kConstantAcceleration)
    ->Unit(benchmark::kMicrosecond);

}  // namespace
