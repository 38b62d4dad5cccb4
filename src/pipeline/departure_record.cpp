#include "deptrack/pipeline/departure_record.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <vector>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/core/hash.hpp"
#include "deptrack/core/json.hpp"
#include "deptrack/fusion/output.hpp"
#include "deptrack/io/tracks.hpp"
#include "deptrack/triangulate/output.hpp"
#include "deptrack/triangulate/sync.hpp"

namespace deptrack::pipeline {
namespace {

namespace fs = std::filesystem;
using nlohmann::ordered_json;

std::string TrackName(std::string_view camera) { return std::string(camera) + "_track2d.csv"; }

// A file's SHA-256, or null when there is no file to hash.
ordered_json HashOrNull(const std::string& path) {
  if (path.empty()) return nullptr;
  try {
    return hash::Sha256HexOfFile(path);
  } catch (const InputError& e) {
    spdlog::warn("{}", e.what());
    return nullptr;
  }
}

// The longest time between two of a camera's consecutive observations
// (of any of its hypotheses, coasting included): a camera that lost its
// stream in the departure shows the outage here. Null with fewer than two.
ordered_json LongestGapS(std::vector<TimeNs> stamps) {
  if (stamps.size() < 2) return nullptr;
  std::sort(stamps.begin(), stamps.end());
  TimeNs longest = 0;
  for (std::size_t i = 1; i < stamps.size(); ++i)
    longest = std::max(longest, stamps[i] - stamps[i - 1]);
  return std::round(ToSeconds(longest) * 1000.0) / 1000.0;
}

ordered_json ToJson(const fusion::FilterStats& f) {
  return {{"measurements", f.measurements},
          {"accepted", f.accepted},
          {"gated", f.gated},
          {"resets", f.resets},
          {"segments", f.segments},
          {"one_camera_restarts", f.one_camera_restarts},
          {"discarded", f.discarded}};
}

ordered_json ToJson(const fusion::AssociationStats& a) {
  return {{"offered", a.offered},       {"passed", a.passed},     {"held", a.held},
          {"selections", a.selections}, {"switches", a.switches}, {"wholes", a.wholes}};
}

// The median time between a camera's consecutive fused detections: its
// frame period as the departure saw it, s (0 with fewer than two).
double FramePeriodS(const std::vector<triangulate::SyncSample>& s) {
  std::vector<TimeNs> dt;
  for (std::size_t i = 1; i < s.size(); ++i) dt.push_back(s[i].t - s[i - 1].t);
  if (dt.empty()) return 0.0;
  std::nth_element(dt.begin(), dt.begin() + static_cast<std::ptrdiff_t>(dt.size() / 2), dt.end());
  return ToSeconds(dt[dt.size() / 2]);
}

}  // namespace

ordered_json CheckSynchronisation(const DepartureSession& d, const DepartureRecordOptions& o) {
  ordered_json out = ordered_json::array();
  if (d.tracks.size() < 2 || o.calibrations.size() != d.tracks.size()) return out;
  std::vector<std::unique_ptr<camera::Camera>> cams;
  std::vector<std::vector<triangulate::SyncSample>> samples(d.tracks.size());
  for (std::size_t i = 0; i < d.tracks.size(); ++i) {
    cams.push_back(o.calibrations[i].MakeCamera());
    const TimeNs offset =
        o.triangulation.apply_clock_offsets ? FromSeconds(o.calibrations[i].fit.clock_offset_s) : 0;
    for (const auto& ob : d.tracks[i].obs)
      if (ob.state == io::DetectionState::kDetected && ob.fused == 1)
        samples[i].push_back(
            {ob.t + offset, ob.px, std::max(ob.sigma_px, o.triangulation.pixel_sigma_px)});
  }
  for (std::size_t i = 1; i < d.tracks.size(); ++i) {
    const auto e =
        triangulate::EstimateSyncOffset(*cams[0], samples[0], *cams[i], samples[i], o.sync);
    const double period = FramePeriodS(samples[i]);
    const bool off = e.trusted && period > 0 && std::abs(e.offset_s) > period;
    if (off)
      spdlog::warn(
          "departure {}: camera '{}' is {:+.0f} ms ± {:.0f} out of step with '{}' (more than its "
          "frame period, {:.0f} ms): its latency_ms or clock offset is wrong",
          d.number, d.tracks[i].camera, e.offset_s * 1e3, e.sigma_s * 1e3, d.tracks[0].camera,
          period * 1e3);
    const auto num = [](double v) { return json::Number(v); };
    out.push_back(
        {{"camera", d.tracks[i].camera},
         {"against", d.tracks[0].camera},
         {"estimated", e.ok},
         {"offset_s", e.ok ? num(e.offset_s) : ordered_json(nullptr)},
         {"sigma_s", e.ok ? num(e.sigma_s) : ordered_json(nullptr)},
         {"trusted", e.trusted},
         {"beyond_frame_period", off},
         {"pairs", e.pairs},
         {"chi2_per_pair", e.ok ? num(e.chi2_per_pair) : ordered_json(nullptr)},
         {"chi2_per_pair_as_stamped", e.ok ? num(e.chi2_per_pair_at_zero) : ordered_json(nullptr)},
         {"note", e.why.empty() ? ordered_json(nullptr) : ordered_json(e.why)}});
  }
  return out;
}

namespace {

std::string Metadata(const DepartureSession& d, const DepartureRecordOptions& o, TimeBase base,
                     const triangulate::JobResult& raw, const std::string& dir,
                     const std::vector<std::string>& names, bool has_configuration,
                     const ordered_json& side, const ordered_json& sync) {
  ordered_json j;
  j["format"] = "deptrack-departure/1";
  j["number"] = d.number;
  j["first_state_utc"] = FormatUtc(d.first_state_t, base);
  j["last_state_utc"] = FormatUtc(d.last_state_t, base);
  j["duration_s"] = ToSeconds(d.last_state_t - d.first_state_t);
  j["end"] = std::string(ToString(d.end));
  j["complete"] = d.end == DepartureEnd::kTracksEnded;
  j["software"] = {{"name", "deptrack"}, {"version", DEPTRACK_VERSION}};
  j["written_utc"] = FormatUtc(NowUtc(), TimeBase::kUnixEpoch);
  j["site"] = {{"name", o.site->name},
               {"file", o.site_file.empty() ? ordered_json(nullptr) : ordered_json(o.site_file)},
               {"sha256", HashOrNull(o.site_file)}};
  ordered_json cals = ordered_json::array();
  for (std::size_t i = 0; i < o.calibrations.size(); ++i) {
    const std::string file = i < o.calibration_files.size() ? o.calibration_files[i] : "";
    cals.push_back({{"camera", o.calibrations[i].name},
                    {"file", file.empty() ? ordered_json(nullptr) : ordered_json(file)},
                    {"sha256", HashOrNull(file)},
                    {"clock_offset_s", o.calibrations[i].fit.clock_offset_s}});
  }
  j["calibrations"] = cals;
  ordered_json cams = ordered_json::array();
  for (const auto& t : d.tracks) {
    std::int64_t det = 0, coast = 0, fused = 0;
    std::vector<TimeNs> stamps;
    stamps.reserve(t.obs.size());
    for (const auto& ob : t.obs) {
      det += ob.state == io::DetectionState::kDetected;
      coast += ob.state == io::DetectionState::kCoasting;
      fused += ob.fused == 1;
      stamps.push_back(ob.t);
    }
    cams.push_back({{"name", t.camera},
                    {"observations", t.obs.size()},
                    {"detections", det},
                    {"coasting", coast},
                    {"fused", fused},
                    {"longest_gap_s", LongestGapS(std::move(stamps))}});
  }
  j["cameras"] = cams;
  j["fusion"] = ToJson(d.fusion_stats);
  j["association"] = ToJson(d.association_stats);
  j["states"] = {{"filtered", d.filtered.size()}, {"smoothed", d.smoothed.size()}};
  j["fault"] = d.fault.empty() ? ordered_json(nullptr) : ordered_json(d.fault);
  j["smoother_error"] =
      d.smoother_error.empty() ? ordered_json(nullptr) : ordered_json(d.smoother_error);
  j["raw_points"] = {{"rows", raw.summary.rows}, {"points", raw.summary.points}};
  j["synchronisation"] = sync;
  j["camera_health"] = o.camera_health ? o.camera_health(d) : ordered_json(nullptr);
  j["side_camera"] = side;
  j["configuration"] = has_configuration ? ordered_json("configuration.toml") : nullptr;
  ordered_json files = ordered_json::array();
  for (const auto& n : names) {
    const std::string path = dir + "/" + n;
    files.push_back({{"name", n},
                     {"bytes", static_cast<std::int64_t>(fs::file_size(path))},
                     {"sha256", hash::Sha256HexOfFile(path)}});
  }
  j["files"] = files;
  return j.dump(2) + "\n";
}

}  // namespace

io::Track2d Detections(const io::Track2d& t) {
  io::Track2d d;
  d.camera = t.camera;
  d.base = t.base;
  for (const auto& o : t.obs)
    if (o.state == io::DetectionState::kDetected) d.obs.push_back(o);
  return d;
}

triangulate::JobResult RawPoints(const std::vector<camera::CameraCalibration>& calibrations,
                                 const std::vector<io::Track2d>& tracks, const site::Site& site,
                                 const triangulate::JobOptions& options) {
  std::vector<io::Track2d> detections;
  for (const auto& t : tracks) {
    detections.push_back(Detections(t));
    if (detections.back().obs.empty()) return {};
  }
  return triangulate::RunJob(calibrations, detections, site, options);
}

std::vector<std::string> TrackProductNames(const std::vector<std::string>& cameras) {
  std::vector<std::string> out;
  for (const auto& c : cameras) out.push_back(TrackName(c));
  for (const char* n : {"points.csv", "filtered.csv", "smoothed.csv"}) out.emplace_back(n);
  return out;
}

std::vector<std::string> WriteTrackProducts(
    const std::function<std::string(std::string_view)>& file,
    const std::vector<io::Track2d>& tracks, const triangulate::JobResult& raw,
    const std::vector<fusion::FusedState>& filtered,
    const std::vector<fusion::FusedState>& smoothed, const site::Site& site, bool write_smoothed) {
  std::vector<std::string> cameras;
  for (const auto& t : tracks) cameras.push_back(t.camera);
  std::vector<std::string> names = TrackProductNames(cameras);
  if (!write_smoothed) names.pop_back();
  for (std::size_t i = 0; i < tracks.size(); ++i) io::WriteTrack2dCsv(file(names[i]), tracks[i]);
  const auto frame = site.Frame();
  const auto runway = site.Runway();
  const TimeBase base = tracks.empty() ? TimeBase::kUnixEpoch : tracks.front().base;
  const std::size_t k = tracks.size();
  triangulate::WritePointsCsv(file(names[k]), raw.rows, base, frame, runway);
  fusion::WriteFusedCsv(file(names[k + 1]), filtered, frame, runway, base, "filtered");
  if (write_smoothed)
    fusion::WriteFusedCsv(file(names[k + 2]), smoothed, frame, runway, base, "smoothed");
  return names;
}

std::string DepartureFolderName(const DepartureSession& d, TimeBase base) {
  // "2013-07-26T11:29:13.200000000Z" → "20130726T112913.200Z".
  const std::string utc = FormatUtc(d.first_state_t, base);
  std::string compact;
  bool fraction = false;
  int digits = 0;
  for (const char c : utc) {
    if (c == '.') {
      fraction = true;
      compact += c;
    } else if (fraction && c >= '0' && c <= '9') {
      if (digits++ < 3) compact += c;
    } else if (c != '-' && c != ':') {
      compact += c;
    }
  }
  if (base == TimeBase::kTimeOfDay) compact = "T" + compact;
  return fmt::format("{}-{:03d}", compact, d.number);
}

namespace {

// The burst's frames as side_NN.jpg; returns departure.json's side_camera.
ordered_json WriteSideBurst(const SideBurst& b, const files::AtomicDirectory& dir, TimeBase base,
                            const std::string& error, std::vector<std::string>& names) {
  ordered_json frames = ordered_json::array();
  const int width = b.wanted >= 100 ? 3 : 2;
  for (std::size_t i = 0; i < b.frames.size(); ++i) {
    const auto& f = b.frames[i];
    const std::string name = fmt::format("side_{:0{}d}.jpg", i, width);
    files::WriteFileAtomically(dir.File(name), std::string(f.jpeg.begin(), f.jpeg.end()));
    names.push_back(name);
    frames.push_back({{"file", name}, {"index", f.index}, {"utc", FormatUtc(f.t, base)}});
  }
  return {{"name", b.camera},
          {"trigger_utc", FormatUtc(b.trigger_t, base)},
          {"wanted", b.wanted},
          {"complete", static_cast<int>(b.frames.size()) >= b.wanted},
          {"error", error.empty() ? ordered_json(nullptr) : ordered_json(error)},
          {"frames", frames}};
}

}  // namespace

std::string WriteDepartureFolder(const DepartureSession& d, const DepartureRecordOptions& o,
                                 const SideBurst* side) {
  if (o.site == nullptr) throw ConfigError("departure record: no site");
  if (o.calibrations.size() != d.tracks.size())
    throw ConfigError(fmt::format("departure record: {} calibrations for {} cameras",
                                  o.calibrations.size(), d.tracks.size()));
  for (std::size_t i = 0; i < d.tracks.size(); ++i)
    if (o.calibrations[i].name != d.tracks[i].camera)
      throw ConfigError(
          fmt::format("departure record: camera {} is '{}' but its calibration is '{}'", i,
                      d.tracks[i].camera, o.calibrations[i].name));
  const TimeBase base = d.tracks.empty() ? TimeBase::kUnixEpoch : d.tracks.front().base;
  const std::string name = DepartureFolderName(d, base);
  std::string path = (fs::path(o.root) / name).string();
  for (int k = 2; fs::exists(path); ++k)
    path = (fs::path(o.root) / fmt::format("{}-{}", name, k)).string();

  files::AtomicDirectory dir(path);
  const auto raw = RawPoints(o.calibrations, d.tracks, *o.site, o.triangulation);
  // A departure recovered from its journal has no smoothed track (the
  // smoother needs the filter that made it): no smoothed.csv, so that the
  // analysis takes its filtered states.
  std::vector<std::string> names =
      WriteTrackProducts([&](std::string_view n) { return dir.File(n); }, d.tracks, raw, d.filtered,
                         d.smoothed, *o.site, d.end != DepartureEnd::kRecovered);
  // The site as it was when recorded (its effective values, which
  // site::SiteFromToml reads back unchanged), so the departure can be
  // analysed wherever it goes (`deptrack analyze`, `deptrack archive`).
  files::WriteFileAtomically(dir.File("site.toml"), site::Describe(*o.site));
  names.emplace_back("site.toml");
  const bool has_configuration = !o.configuration.empty();
  if (has_configuration) {
    files::WriteFileAtomically(dir.File("configuration.toml"), o.configuration);
    names.emplace_back("configuration.toml");
  }
  const ordered_json side_json =
      side ? WriteSideBurst(*side, dir, base, o.side_camera ? o.side_camera->error() : "", names)
           : ordered_json(nullptr);
  ordered_json sync = ordered_json::array();
  try {
    sync = CheckSynchronisation(d, o);
  } catch (const std::exception& e) {  // a check that fails costs the check, not the departure
    spdlog::error("departure {}: synchronisation check: {}", d.number, e.what());
  }
  if (o.sync_report) o.sync_report(sync);
  files::WriteFileAtomically(
      dir.File("departure.json"),
      Metadata(d, o, base, raw, dir.temp_path(), names, has_configuration, side_json, sync));
  dir.Commit();
  return path;
}

DepartureRecorder::DepartureRecorder(DepartureRecordOptions options, Handoff handoff)
    : options_(std::move(options)), handoff_(std::move(handoff)) {
  if (options_.site == nullptr) throw ConfigError("departure record: no site");
  if (options_.root.empty()) throw ConfigError("departure record: no folder");
  files::EnsureWritableDirectory(options_.root, "departure folder");
  unfinished_removed_ = files::RemoveUnfinishedDirectories(options_.root);
  if (unfinished_removed_ > 0)
    spdlog::warn("{}: removed {} departure folder(s) whose writing was cut off", options_.root,
                 unfinished_removed_);
  if (options_.journal) {
    journal_ =
        std::make_unique<DepartureJournal>((fs::path(options_.root) / kJournalName).string());
    recent_.resize(options_.calibrations.size());
    Recover();
  }
}

// The departure a crash left open: written from its journal, marked
// recovered; the journal goes only once the folder is written.
void DepartureRecorder::Recover() {
  std::string damage;
  auto d = DepartureJournal::Recover(journal_->path(), &damage);
  if (!damage.empty()) spdlog::warn("departure journal: {}", damage);
  if (!d) {
    if (fs::exists(journal_->path())) journal_->Finish();  // nothing in it to keep
    return;
  }
  if (d->filtered.empty() || d->tracks.size() != options_.calibrations.size()) {
    spdlog::warn(
        "departure journal {}: departure {} has {} states and {} cameras (this "
        "configuration: {}); nothing to write",
        journal_->path(), d->number, d->filtered.size(), d->tracks.size(),
        options_.calibrations.size());
    journal_->Finish();
    return;
  }
  // The cameras' health is the new run's, not the crashed one's.
  DepartureRecordOptions o = options_;
  o.camera_health = nullptr;
  try {
    recovered_ = WriteDepartureFolder(*d, o);
  } catch (const std::exception& e) {
    // The journal stays for the next start.
    spdlog::error("departure journal {}: the departure left open could not be written: {}",
                  journal_->path(), e.what());
    return;
  }
  spdlog::warn(
      "departure {} was open when the service stopped unexpectedly: recovered from its "
      "journal ({} states, not smoothed): {}",
      d->number, d->filtered.size(), recovered_);
  journal_->Finish();
  folders_.push_back(recovered_);
  if (handoff_) handoff_(recovered_, *d);
}

void DepartureRecorder::OnObservation(int camera, const io::Observation2d& obs) {
  if (!journal_) return;
  if (journal_->open()) {
    journal_->Observation(camera, obs);
    return;
  }
  // No departure open: what its preroll may need (a little more: the
  // cameras' clocks differ by their offsets).
  auto& r = recent_.at(static_cast<std::size_t>(camera));
  r.push_back(obs);
  const TimeNs keep = FromSeconds(options_.preroll_s + 2.0);
  while (!r.empty() && obs.t - r.front().t > keep) r.pop_front();
}

void DepartureRecorder::OnState(const fusion::FusedState& state) {
  if (journal_) journal_->State(state);
}

void DepartureRecorder::OnDepartureStart(int number, TimeNs t) {
  if (options_.side_camera) options_.side_camera->Trigger(t);
  if (!journal_) return;
  std::vector<io::Track2d> preroll(options_.calibrations.size());
  const TimeNs from = t - FromSeconds(options_.preroll_s);
  for (std::size_t i = 0; i < preroll.size(); ++i) {
    preroll[i].camera = options_.calibrations[i].name;
    const TimeNs offset = options_.triangulation.apply_clock_offsets
                              ? FromSeconds(options_.calibrations[i].fit.clock_offset_s)
                              : 0;
    preroll[i].base = TimeBase::kUnixEpoch;  // the journal is the live service's: UTC stamps
    for (const auto& o : recent_[i])
      if (o.t + offset >= from) preroll[i].obs.push_back(o);
    recent_[i].clear();
  }
  journal_->Start(number, t, preroll);
}

void DepartureRecorder::OnDeparture(const DepartureSession& d) {
  std::optional<SideBurst> side;
  if (options_.side_camera) {
    options_.side_camera->WaitComplete(options_.side_wait);
    side = options_.side_camera->Take();
  }
  const std::string folder = WriteDepartureFolder(d, options_, side ? &*side : nullptr);
  if (journal_) journal_->Finish();
  folders_.push_back(folder);
  spdlog::info("departure {} ({}, {} states): {}", d.number, ToString(d.end), d.smoothed.size(),
               folder);
  if (handoff_) handoff_(folder, d);
}

}  // namespace deptrack::pipeline
