#include "deptrack/pipeline/journal.hpp"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"

namespace deptrack::pipeline {
namespace {

using nlohmann::json;

std::int64_t SteadyNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

json ObservationJson(int camera, const io::Observation2d& o) {
  return {{"k", "obs"},
          {"c", camera},
          {"t", o.t},
          {"f", o.frame},
          {"px", {o.px.x(), o.px.y()}},
          {"a", o.area_px},
          {"box", {o.bbox.x, o.bbox.y, o.bbox.width, o.bbox.height}},
          {"s", static_cast<int>(o.state)},
          {"sg", o.sigma_px},
          {"tr", o.track},
          {"fu", o.fused}};
}

io::Observation2d ObservationFrom(const json& j) {
  io::Observation2d o;
  o.t = j.at("t").get<TimeNs>();
  o.frame = j.at("f").get<std::int64_t>();
  o.px = {j.at("px").at(0).get<double>(), j.at("px").at(1).get<double>()};
  o.area_px = j.at("a").get<double>();
  const auto& b = j.at("box");
  o.bbox = {b.at(0).get<int>(), b.at(1).get<int>(), b.at(2).get<int>(), b.at(3).get<int>()};
  const int s = j.at("s").get<int>();
  if (s < 0 || s > 2) throw std::out_of_range("detection state");
  o.state = static_cast<io::DetectionState>(s);
  o.sigma_px = j.at("sg").get<double>();
  o.track = j.at("tr").get<int>();
  o.fused = j.at("fu").get<int>();
  return o;
}

template <typename M>
json MatrixJson(const M& m) {
  json a = json::array();
  for (int i = 0; i < m.size(); ++i) a.push_back(m.data()[i]);
  return a;
}

template <typename M>
void MatrixFrom(const json& a, M& m) {
  if (!a.is_array() || static_cast<int>(a.size()) != m.size())
    throw std::out_of_range("matrix size");
  for (int i = 0; i < m.size(); ++i) m.data()[i] = a.at(static_cast<std::size_t>(i)).get<double>();
}

json StateJson(const fusion::FusedState& s) {
  return {{"k", "state"},
          {"t", s.t},
          {"p", MatrixJson(s.p_enu_m)},
          {"v", MatrixJson(s.v_enu_mps)},
          {"P", MatrixJson(s.p_cov_m2)},
          {"V", MatrixJson(s.v_cov)},
          {"seg", s.segment},
          {"n", s.n_updates},
          {"cams", s.cameras},
          {"size", s.size_m}};
}

fusion::FusedState StateFrom(const json& j) {
  fusion::FusedState s;
  s.t = j.at("t").get<TimeNs>();
  MatrixFrom(j.at("p"), s.p_enu_m);
  MatrixFrom(j.at("v"), s.v_enu_mps);
  MatrixFrom(j.at("P"), s.p_cov_m2);
  MatrixFrom(j.at("V"), s.v_cov);
  s.segment = j.at("seg").get<int>();
  s.n_updates = j.at("n").get<int>();
  s.cameras = j.at("cams").get<std::string>();
  s.size_m = j.at("size").get<double>();
  return s;
}

}  // namespace

DepartureJournal::DepartureJournal(std::string path, double sync_every_s)
    : path_(std::move(path)), sync_every_s_(sync_every_s) {}

DepartureJournal::~DepartureJournal() {
  if (fd_ >= 0) {
    try {
      SyncIfDue(true);
    } catch (const std::exception& e) {
      spdlog::error("{}", e.what());
    }
    ::close(fd_);
  }
}

void DepartureJournal::Start(int number, TimeNs first_state_t,
                             const std::vector<io::Track2d>& preroll) {
  if (fd_ >= 0) ::close(fd_);
  buffer_.clear();
  fd_ = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | O_NOFOLLOW, 0640);
  if (fd_ < 0)
    throw InputError(fmt::format("{}: cannot open the journal: {}", path_, std::strerror(errno)));
  json cams = json::array();
  for (const auto& t : preroll)
    cams.push_back({{"name", t.camera}, {"base", t.base == TimeBase::kUnixEpoch ? "utc" : "tod"}});
  Append(json{{"k", "start"}, {"number", number}, {"t", first_state_t}, {"cameras", cams}}.dump());
  for (std::size_t c = 0; c < preroll.size(); ++c)
    for (const auto& o : preroll[c].obs) Append(ObservationJson(static_cast<int>(c), o).dump());
  SyncIfDue(true);
  files::SyncDirectory(files::ParentDirectory(path_));  // the journal's name is durable too
}

void DepartureJournal::Observation(int camera, const io::Observation2d& obs) {
  if (fd_ < 0) return;
  Append(ObservationJson(camera, obs).dump());
  SyncIfDue(false);
}

void DepartureJournal::State(const fusion::FusedState& state) {
  if (fd_ < 0) return;
  Append(StateJson(state).dump());
  SyncIfDue(false);
}

void DepartureJournal::Finish() {
  if (fd_ >= 0) {
    ::close(fd_);
    fd_ = -1;
  }
  buffer_.clear();
  if (::unlink(path_.c_str()) != 0 && errno != ENOENT)
    throw InputError(fmt::format("{}: cannot remove the journal: {}", path_, std::strerror(errno)));
  files::SyncDirectory(files::ParentDirectory(path_));
}

void DepartureJournal::Append(const std::string& line) {
  buffer_ += line;
  buffer_ += '\n';
}

void DepartureJournal::SyncIfDue(bool force) {
  const std::int64_t now = SteadyNs();
  if (!force && now - last_sync_ns_ < static_cast<std::int64_t>(sync_every_s_ * 1e9)) return;
  std::size_t done = 0;
  while (done < buffer_.size()) {
    const ssize_t n = ::write(fd_, buffer_.data() + done, buffer_.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw InputError(
          fmt::format("{}: cannot write the journal: {}", path_, std::strerror(errno)));
    }
    done += static_cast<std::size_t>(n);
  }
  buffer_.clear();
  if (::fdatasync(fd_) != 0)
    throw InputError(fmt::format("{}: cannot flush the journal: {}", path_, std::strerror(errno)));
  last_sync_ns_ = now;
}

std::optional<DepartureSession> DepartureJournal::Recover(const std::string& path,
                                                          std::string* error) {
  std::ifstream in(path);
  if (!in) return std::nullopt;
  std::optional<DepartureSession> d;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (in.eof()) break;  // no newline: a line the crash cut off
    try {
      const json j = json::parse(line);
      const std::string kind = j.at("k").get<std::string>();
      if (kind == "start") {
        d.emplace();
        d->number = j.at("number").get<int>();
        d->first_state_t = j.at("t").get<TimeNs>();
        d->end = DepartureEnd::kRecovered;
        for (const auto& c : j.at("cameras")) {
          io::Track2d t;
          t.camera = c.at("name").get<std::string>();
          t.base = c.at("base").get<std::string>() == "utc" ? TimeBase::kUnixEpoch
                                                            : TimeBase::kTimeOfDay;
          d->tracks.push_back(std::move(t));
        }
      } else if (!d) {
        throw std::runtime_error("a line before the departure's start");
      } else if (kind == "obs") {
        const int c = j.at("c").get<int>();
        if (c < 0 || c >= static_cast<int>(d->tracks.size()))
          throw std::out_of_range("camera index");
        d->tracks[static_cast<std::size_t>(c)].obs.push_back(ObservationFrom(j));
      } else if (kind == "state") {
        d->filtered.push_back(StateFrom(j));
      } else {
        throw std::runtime_error("unknown kind '" + kind + "'");
      }
    } catch (const std::exception& e) {
      if (error)
        *error = fmt::format("{}:{}: {}; what follows is not read", path, number, e.what());
      break;
    }
  }
  if (!d) return std::nullopt;
  // The states as the filter emitted them (what a restart would later
  // have replaced is among them).
  if (!d->filtered.empty()) {
    d->first_state_t = d->filtered.front().t;
    d->last_state_t = d->filtered.back().t;
  }
  for (auto& t : d->tracks)
    std::stable_sort(t.obs.begin(), t.obs.end(),
                     [](const auto& a, const auto& b) { return a.t < b.t; });
  return d;
}

}  // namespace deptrack::pipeline
