#include "deptrack/fusion/filter.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "core/numeric.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/triangulate/triangulate.hpp"

namespace deptrack::fusion {
namespace {

// Measurements older than this before the newest are dropped from the
// initialisation buffer: only the latest sample of each camera and the one
// before it are ever used.
constexpr std::size_t kMaxBuffer = 64;
// Below this speed the heading is too uncertain to orient the centroid model.
constexpr double kMinCentroidModelSpeedMps = 10.0;

void AddName(std::string& joined, const std::string& name) {
  std::size_t pos = 0;
  while (pos <= joined.size()) {  // already listed?
    const std::size_t end = std::min(joined.find('+', pos), joined.size());
    if (joined.compare(pos, end - pos, name) == 0 && end - pos == name.size()) return;
    pos = end + 1;
  }
  joined += (joined.empty() ? "" : "+") + name;
}

}  // namespace

std::string_view ToString(MotionModel m) {
  return m == MotionModel::kConstantVelocity ? "cv" : "ca";
}

std::string_view ToString(Outcome o) {
  switch (o) {
    case Outcome::kBuffered:
      return "buffered";
    case Outcome::kInitialised:
      return "initialised";
    case Outcome::kAccepted:
      return "accepted";
    case Outcome::kGated:
      return "gated";
    case Outcome::kReset:
      return "reset";
  }
  return "?";
}

std::string FilterOptions::Validate() const {
  if (model != MotionModel::kConstantVelocity && model != MotionModel::kConstantAcceleration)
    return "model must be constant velocity or constant acceleration";
  if (!PositiveFinite(accel_psd))
    return fmt::format("accel_psd must be > 0 m²/s³ (is {})", accel_psd);
  if (!PositiveFinite(jerk_psd)) return fmt::format("jerk_psd must be > 0 m²/s⁵ (is {})", jerk_psd);
  if (!(gate_chi2 > 0.0)) return fmt::format("gate_chi2 must be > 0 (is {})", gate_chi2);
  if (restart_confirm_hits < 1)
    return fmt::format("restart_confirm_hits must be >= 1 (is {})", restart_confirm_hits);
  if (!PositiveFinite(restart_window_s))
    return fmt::format("restart_window_s must be > 0 s (is {})", restart_window_s);
  if (update_iterations < 1)
    return fmt::format("update_iterations must be >= 1 (is {})", update_iterations);
  if (max_consecutive_gated < 1)
    return fmt::format("max_consecutive_gated must be >= 1 (is {})", max_consecutive_gated);
  if (!PositiveFinite(max_coast_s))
    return fmt::format("max_coast_s must be > 0 s (is {})", max_coast_s);
  if (!PositiveFinite(init_max_dt_s))
    return fmt::format("init_max_dt_s must be > 0 s (is {})", init_max_dt_s);
  if (!PositiveFinite(init_velocity_sigma_mps))
    return fmt::format("init_velocity_sigma_mps must be > 0 (is {})", init_velocity_sigma_mps);
  if (!PositiveFinite(init_accel_sigma_mps2))
    return fmt::format("init_accel_sigma_mps2 must be > 0 (is {})", init_accel_sigma_mps2);
  if (!(init_min_angle_deg >= 0.0 && init_min_angle_deg < 90.0))
    return fmt::format("init_min_angle_deg must be in [0, 90) (is {})", init_min_angle_deg);
  return "";
}

StereoFilter::StereoFilter(std::vector<const camera::Camera*> cameras,
                           std::vector<std::string> camera_names, const FilterOptions& opts)
    : cameras_(std::move(cameras)), names_(std::move(camera_names)), opts_(opts) {
  if (const std::string msg = opts_.Validate(); !msg.empty())
    throw ConfigError("fusion filter: " + msg);
  if (cameras_.size() < 2)
    throw ConfigError(
        fmt::format("fusion filter: need at least two cameras (have {})", cameras_.size()));
  if (names_.size() != cameras_.size())
    throw ConfigError(fmt::format("fusion filter: {} cameras but {} camera names", cameras_.size(),
                                  names_.size()));
  for (std::size_t i = 0; i < cameras_.size(); ++i) {
    if (cameras_[i] == nullptr)
      throw ConfigError(fmt::format("fusion filter: camera {} ('{}') is null", i, names_[i]));
  }
  n_ = kalman::StateSize(opts_.model);
  gated_streak_.assign(cameras_.size(), 0);
}

const std::vector<FusedState>& StereoFilter::Filtered() const { return filtered_; }

std::optional<FusedState> StereoFilter::Current() const {
  if (!tracking_ || filtered_.empty()) return std::nullopt;
  return filtered_.back();
}

FusedState StereoFilter::MakeState(const Eigen::VectorXd& x, const Eigen::MatrixXd& p,
                                   TimeNs t) const {
  return MakeState(x, p, t, size_.SizeM(), segment_);
}

FusedState StereoFilter::MakeState(const Eigen::VectorXd& x, const Eigen::MatrixXd& p, TimeNs t,
                                   double size_m, int segment) const {
  FusedState s;
  s.t = t;
  s.p_enu_m = x.head<3>();
  s.v_enu_mps = x.segment<3>(3);
  s.size_m = size_m;
  s.p_cov_m2 = p.block<3, 3>(0, 0) + SystematicCovariance(s.p_enu_m, s.v_enu_mps, s.size_m);
  s.v_cov = p.block<3, 3>(3, 3);
  s.segment = segment;
  return s;
}

Eigen::Matrix3d StereoFilter::SystematicCovariance(const Eigen::Vector3d& p,
                                                   const Eigen::Vector3d& v, double size_m) const {
  if (!opts_.systematic) return Eigen::Matrix3d::Zero();
  return opts_.systematic->Covariance(p, v, opts_.systematic->ViewsSeeing(p), size_m);
}

void StereoFilter::EndTrack() {
  tracking_ = false;
  candidate_.reset();
  ++stats_.resets;
  std::fill(gated_streak_.begin(), gated_streak_.end(), 0);
  gated_streak_all_ = 0;
}

std::size_t StereoFilter::Restart(std::optional<TimeNs> discard_from) {
  std::size_t dropped = 0;
  if (tracking_) {
    if (discard_from) dropped = DropLiveStatesFrom(*discard_from);
    EndTrack();
  }
  buffer_.clear();
  return dropped;
}

std::size_t StereoFilter::DropLiveStatesFrom(TimeNs t) {
  std::size_t dropped = 0;
  while (!filtered_.empty() && filtered_.back().segment == segment_ && filtered_.back().t >= t) {
    filtered_.pop_back();
    steps_.pop_back();
    ++dropped;
  }
  // A segment dropped whole leaves no gap in the numbering.
  if (filtered_.empty() || filtered_.back().segment != segment_) --segment_;
  stats_.discarded += static_cast<std::int64_t>(dropped);
  return dropped;
}

std::optional<StereoFilter::Start> StereoFilter::FreshStart(const PixelMeasurement& m) const {
  // The newest sample is m; every other camera's latest sample is no later.
  // Triangulate at that other sample's time t_o, m's camera interpolated to
  // t_o between its previous sample and m when they bracket t_o closely
  // enough, else taken as is when within init_max_dt_s.
  const TimeNs max_dt = FromSeconds(opts_.init_max_dt_s);
  const PixelMeasurement* prev_same = nullptr;
  for (auto it = buffer_.rbegin(); it != buffer_.rend(); ++it) {
    if (it->camera == m.camera && it->t < m.t) {
      prev_same = &*it;
      break;
    }
  }
  for (std::size_t c = 0; c < cameras_.size(); ++c) {
    if (static_cast<int>(c) == m.camera) continue;
    const PixelMeasurement* other = nullptr;
    for (auto it = buffer_.rbegin(); it != buffer_.rend(); ++it) {
      if (it->camera == static_cast<int>(c)) {
        other = &*it;
        break;
      }
    }
    if (other == nullptr || m.t - other->t > max_dt) continue;
    Eigen::Vector2d px = m.px;
    double sigma = m.sigma_px;
    bool interpolated = false;
    if (prev_same != nullptr && prev_same->t <= other->t && other->t - prev_same->t <= max_dt &&
        m.t > prev_same->t) {
      const double w =
          static_cast<double>(other->t - prev_same->t) / static_cast<double>(m.t - prev_same->t);
      px = (1.0 - w) * prev_same->px + w * m.px;
      sigma = std::max(prev_same->sigma_px, m.sigma_px);
      interpolated = true;
    }
    const std::vector<triangulate::View> views = {
        {cameras_[c], other->px, other->sigma_px, names_[c]},
        {cameras_[m.camera], px, sigma, names_[m.camera]}};
    const triangulate::Estimate e = triangulate::Triangulate(views, triangulate::Method::kOptimal);
    // (Not ok includes two pixels of no one point, kInconsistent: a false
    // detection paired with the aircraft is off the epipolar line.)
    if (!e.ok() || !e.has_covariance || e.intersection_angle_deg < opts_.init_min_angle_deg)
      continue;
    // Position and its covariance from the triangulation, velocity (and
    // acceleration) from the broad prior.
    Start st;
    st.t = interpolated ? other->t : m.t;
    st.camera_a = static_cast<int>(c);
    st.camera_b = m.camera;
    st.consumed = interpolated ? 3 : 2;
    st.x = Eigen::VectorXd::Zero(n_);
    st.x.head<3>() = e.p_enu_m;
    st.p = Eigen::MatrixXd::Zero(n_, n_);
    st.p.block<3, 3>(0, 0) = e.covariance_enu_m2;
    st.p.block<3, 3>(3, 3) =
        opts_.init_velocity_sigma_mps * opts_.init_velocity_sigma_mps * Eigen::Matrix3d::Identity();
    if (n_ == 9) {
      st.p.block<3, 3>(6, 6) =
          opts_.init_accel_sigma_mps2 * opts_.init_accel_sigma_mps2 * Eigen::Matrix3d::Identity();
    }
    return st;
  }
  return std::nullopt;
}

namespace {

kalman::Step FirstStep(TimeNs t, const Eigen::VectorXd& x, const Eigen::MatrixXd& p) {
  kalman::Step step;
  step.t = t;
  step.first = true;
  step.x_pred = step.x_filt = x;
  step.p_pred = step.p_filt = p;
  step.transition = Eigen::MatrixXd::Identity(x.size(), x.size());
  return step;
}

}  // namespace

StereoFilter::Run StereoFilter::StartRun(const Start& st) const {
  Run run;
  run.x = st.x;
  run.p = st.p;
  run.t0 = st.t;
  run.consumed = st.consumed;
  run.steps.push_back(FirstStep(st.t, st.x, st.p));
  FusedState s = MakeState(st.x, st.p, st.t, 0.0, segment_ + 1);
  s.n_updates = 2;
  AddName(s.cameras, names_[st.camera_a]);
  AddName(s.cameras, names_[st.camera_b]);
  run.filtered.push_back(std::move(s));
  return run;
}

void StereoFilter::BeginSegment(Run run) {
  ++segment_;
  ++stats_.segments;
  stats_.initialised_with += run.consumed;
  segment_size_m_.resize(static_cast<std::size_t>(segment_) + 1);
  segment_size_m_.back() = run.size.SizeM();
  for (kalman::Step& st : run.steps) steps_.push_back(std::move(st));
  for (FusedState& s : run.filtered) {
    s.segment = segment_;
    filtered_.push_back(std::move(s));
  }
  x_ = std::move(run.x);
  p_ = std::move(run.p);
  size_ = run.size;
  tracking_ = true;
  buffer_.clear();
  std::fill(gated_streak_.begin(), gated_streak_.end(), 0);
  gated_streak_all_ = 0;
}

bool StereoFilter::TryInitialise(const PixelMeasurement& m) {
  const std::optional<Start> st = FreshStart(m);
  if (st) BeginSegment(StartRun(*st));
  return st.has_value();
}

StereoFilter::Proposal StereoFilter::Propose(const Eigen::VectorXd& x0, const Eigen::MatrixXd& p0,
                                             TimeNs t_last, const PixelMeasurement& m) const {
  // Predict to m.t (a new step), or update the last step again when m has
  // its time stamp (another camera's frame at the same instant).
  Proposal pr;
  pr.new_step = m.t > t_last;
  pr.x = x0;
  pr.p = p0;
  if (pr.new_step) {
    const double dt = ToSeconds(m.t - t_last);
    pr.f = kalman::Transition(opts_.model, dt);
    const double psd =
        opts_.model == MotionModel::kConstantVelocity ? opts_.accel_psd : opts_.jerk_psd;
    pr.x = pr.f * x0;
    pr.p = pr.f * p0 * pr.f.transpose() + kalman::ProcessNoise(opts_.model, dt, psd);
  }
  pr.x_pred = pr.x;
  pr.p_pred = pr.p;

  const camera::Camera& cam = *cameras_[m.camera];
  const kalman::MeasurementModel model =
      [&](const Eigen::VectorXd& xi) -> std::optional<kalman::Linearisation> {
    const Eigen::Vector3d pos = xi.head<3>();
    std::optional<Eigen::Vector2d> h = cam.Project(pos);
    if (!h) return std::nullopt;
    // A known type: predict the silhouette's centroid, not the reference
    // point (only once the velocity, hence the heading, is known).
    if (opts_.centroid_model && xi.segment<3>(3).norm() >= kMinCentroidModelSpeedMps) {
      if (const auto o = opts_.centroid_model->OffsetPx(cam, pos, xi.segment<3>(3))) *h += *o;
    }
    kalman::Linearisation lin{*h, Eigen::MatrixXd::Zero(2, n_)};
    lin.jac.leftCols<3>() = cam.ProjectionJacobian(pos);
    return lin;
  };
  const Eigen::MatrixXd r = m.sigma_px * m.sigma_px * Eigen::Matrix2d::Identity();
  const double d2 =
      kalman::IteratedUpdate(pr.x, pr.p, m.px, model, r, opts_.gate_chi2, opts_.update_iterations);
  pr.accepted = d2 <= opts_.gate_chi2;
  return pr;
}

void StereoFilter::Record(const Proposal& pr, const PixelMeasurement& m,
                          std::vector<kalman::Step>& steps, std::vector<FusedState>& filtered,
                          triangulate::SizeEstimate& size, int segment) const {
  size.Add(triangulate::SizeEstimate::ExtentM(*cameras_[m.camera], pr.x.head<3>(), m.extent_px));
  if (pr.new_step) {
    kalman::Step step;
    step.t = m.t;
    step.first = false;
    step.x_pred = pr.x_pred;
    step.p_pred = pr.p_pred;
    step.x_filt = pr.x;
    step.p_filt = pr.p;
    step.transition = pr.f;
    steps.push_back(std::move(step));
    FusedState s = MakeState(pr.x, pr.p, m.t, size.SizeM(), segment);
    s.n_updates = 1;
    s.cameras = names_[m.camera];
    filtered.push_back(std::move(s));
  } else {
    steps.back().x_filt = pr.x;
    steps.back().p_filt = pr.p;
    FusedState& s = filtered.back();
    const int n_updates = s.n_updates + 1;
    std::string cams = s.cameras;
    s = MakeState(pr.x, pr.p, m.t, size.SizeM(), segment);
    s.n_updates = n_updates;
    AddName(cams, names_[m.camera]);
    s.cameras = std::move(cams);
  }
}

Outcome StereoFilter::Add(const PixelMeasurement& m) {
  if (m.camera < 0 || m.camera >= static_cast<int>(cameras_.size()))
    throw InputError(fmt::format("fusion: measurement at {} has camera index {} (have {} cameras)",
                                 FormatUtc(m.t, TimeBase::kUnixEpoch), m.camera, cameras_.size()));
  if (!std::isfinite(m.px.x()) || !std::isfinite(m.px.y()))
    throw InputError(fmt::format("fusion: {} measurement at frame {} has a non-finite pixel",
                                 names_[m.camera], m.frame));
  if (!PositiveFinite(m.sigma_px))
    throw InputError(fmt::format("fusion: {} measurement at frame {} has sigma_px {} (must be > 0)",
                                 names_[m.camera], m.frame, m.sigma_px));
  if (any_ && m.t < last_t_)
    throw InputError(
        fmt::format("fusion: {} measurement at frame {} is {:.6f} s earlier than the previous one; "
                    "measurements must come in non-decreasing time",
                    names_[m.camera], m.frame, ToSeconds(last_t_ - m.t)));
  any_ = true;
  last_t_ = m.t;
  ++stats_.measurements;

  const auto buffer = [&] {
    buffer_.push_back(m);
    // Only the newest few samples per camera matter (see TryInitialise).
    const TimeNs keep = FromSeconds(4.0 * opts_.init_max_dt_s);
    std::erase_if(buffer_, [&](const PixelMeasurement& b) { return m.t - b.t > keep; });
    if (buffer_.size() > kMaxBuffer)
      buffer_.erase(buffer_.begin(),
                    buffer_.begin() + static_cast<std::ptrdiff_t>(buffer_.size() - kMaxBuffer));
  };

  if (!tracking_) {
    const bool ok = TryInitialise(m);
    if (!ok) buffer();
    return ok ? Outcome::kInitialised : Outcome::kBuffered;
  }

  if (ToSeconds(m.t - steps_.back().t) > opts_.max_coast_s) {
    EndTrack();
    buffer_.clear();  // everything in it is older than the coast limit
    buffer();
    return Outcome::kReset;
  }
  if (StepCandidate(m)) return Outcome::kReset;

  const Proposal pr = Propose(x_, p_, steps_.back().t, m);
  if (!pr.accepted) {
    ++stats_.gated;
    ++gated_streak_[m.camera];
    ++gated_streak_all_;
    buffer();
    const int n_cam = static_cast<int>(cameras_.size());
    const bool all_cameras = std::all_of(gated_streak_.begin(), gated_streak_.end(),
                                         [&](int s) { return s >= opts_.max_consecutive_gated; });
    if (all_cameras || gated_streak_all_ >= opts_.max_consecutive_gated * n_cam) {
      // The track has been lost (or has locked onto something else): start
      // again from the recent measurements, which the gate rejected.
      EndTrack();
      TryInitialise(m);
      return Outcome::kReset;
    }
    ProposeRestart(m);
    return Outcome::kGated;
  }

  ++stats_.accepted;
  gated_streak_[m.camera] = 0;
  gated_streak_all_ = 0;
  buffer();  // the latest accepted samples: a restart pairs with them
  x_ = pr.x;
  p_ = pr.p;
  Record(pr, m, steps_, filtered_, size_, segment_);
  segment_size_m_[static_cast<std::size_t>(segment_)] = size_.SizeM();
  if (candidate_ && !LockedOut()) {
    // Every camera supports the live track again: it is kept.
    candidate_.reset();
    ++stats_.candidates_dropped;
  }
  ProposeRestart(m);
  return Outcome::kAccepted;
}

// One camera's measurements keep being refused while another camera's are
// accepted: the track follows that other camera alone (a wrong start, an
// early bad triangulation). A track both cameras support is preferred: when
// m and another camera's latest sample are of one point (a consistent fresh
// triangulation), a candidate starts from them. Tried on each measurement
// of either camera: frames are not synchronised, so only one of the two
// finds its partner close enough in time.
bool StereoFilter::LockedOut() const {
  const bool locked_out = std::any_of(gated_streak_.begin(), gated_streak_.end(),
                                      [&](int s) { return s >= opts_.max_consecutive_gated; });
  const bool accepted =
      std::any_of(gated_streak_.begin(), gated_streak_.end(), [](int s) { return s == 0; });
  return locked_out && accepted;
}

void StereoFilter::ProposeRestart(const PixelMeasurement& m) {
  if (candidate_ || !LockedOut()) return;
  const std::optional<Start> st = FreshStart(m);
  if (!st) return;
  Candidate c{StartRun(*st), std::vector<int>(cameras_.size(), 0)};
  ++c.accepted[static_cast<std::size_t>(st->camera_a)];
  ++c.accepted[static_cast<std::size_t>(st->camera_b)];
  candidate_ = std::move(c);
}

bool StereoFilter::StepCandidate(const PixelMeasurement& m) {
  if (!candidate_) return false;
  Run& run = candidate_->run;
  if (ToSeconds(m.t - run.t0) > opts_.restart_window_s) {
    candidate_.reset();
    ++stats_.candidates_dropped;
    return false;
  }
  const Proposal pr = Propose(run.x, run.p, run.steps.back().t, m);
  if (!pr.accepted) return false;
  run.x = pr.x;
  run.p = pr.p;
  Record(pr, m, run.steps, run.filtered, run.size, segment_ + 1);
  std::vector<int>& accepted = candidate_->accepted;
  ++accepted[static_cast<std::size_t>(m.camera)];
  if (std::any_of(accepted.begin(), accepted.end(),
                  [&](int n) { return n < opts_.restart_confirm_hits; }))
    return false;

  // Confirmed: the live track's states since the candidate's start were
  // of one camera alone; the candidate's replace them as a new segment.
  Run confirmed = std::move(run);
  DropLiveStatesFrom(confirmed.t0);
  EndTrack();  // (also drops the candidate)
  ++stats_.one_camera_restarts;
  BeginSegment(std::move(confirmed));
  return true;
}

std::vector<FusedState> StereoFilter::Smoothed() const {
  const kalman::Smoothed sm = kalman::RtsSmooth(steps_);
  std::vector<FusedState> out;
  out.reserve(steps_.size());
  for (std::size_t k = 0; k < steps_.size(); ++k) {
    FusedState s = filtered_[k];
    s.p_enu_m = sm.x[k].head<3>();
    s.v_enu_mps = sm.x[k].segment<3>(3);
    s.size_m = segment_size_m_[static_cast<std::size_t>(s.segment)];
    s.p_cov_m2 = sm.p[k].block<3, 3>(0, 0) + SystematicCovariance(s.p_enu_m, s.v_enu_mps, s.size_m);
    s.v_cov = sm.p[k].block<3, 3>(3, 3);
    out.push_back(std::move(s));
  }
  return out;
}

FusionResult FuseOffline(const std::vector<const camera::Camera*>& cameras,
                         const std::vector<std::string>& names,
                         std::vector<PixelMeasurement> measurements, const FilterOptions& opts) {
  std::stable_sort(measurements.begin(), measurements.end(),
                   [](const PixelMeasurement& a, const PixelMeasurement& b) { return a.t < b.t; });
  StereoFilter filter(cameras, names, opts);
  for (const PixelMeasurement& m : measurements) filter.Add(m);
  FusionResult r;
  r.filtered = filter.Filtered();
  r.smoothed = filter.Smoothed();
  r.stats = filter.stats();
  return r;
}

}  // namespace deptrack::fusion
