#include "deptrack/fusion/association.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

#include "core/numeric.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/triangulate/systematic.hpp"
#include "deptrack/triangulate/triangulate.hpp"

namespace deptrack::fusion {
namespace {

// The departure fit's bounds must hold with this many standard errors to
// spare (one-sided p ≈ 0.023 of a wrong verdict at each look).
constexpr double kSignificance = 2.0;
// Each pixel enters about two evaluations (at its own instant, and
// interpolated at the other camera's), so the evaluations' errors are not
// independent: their covariances are scaled up by this in the fit.
constexpr double kSharedPixels = 2.0;
// Bounds on the samples per hypothesis and evaluations per pair within
// history_s, whatever the stamps (2 s at 500 Hz).
constexpr std::size_t kMaxHistory = 1024;
// forget_s and history_s beyond an hour are mistakes (and would take stamp
// arithmetic near its limits).
constexpr double kMaxHorizonS = 3600.0;

template <typename T>
void TrimFront(std::deque<T>& d, TimeNs oldest, std::size_t keep_at_least) {
  while (d.size() > keep_at_least && (d.front().t < oldest || d.size() > kMaxHistory))
    d.pop_front();
}

}  // namespace

std::string AssociationOptions::Validate() const {
  if (min_consistent < 1) return fmt::format("min_consistent must be >= 1 (is {})", min_consistent);
  if (window < min_consistent)
    return fmt::format("window must be >= min_consistent ({}) (is {})", min_consistent, window);
  if (!PositiveFinite(max_pair_dt_s))
    return fmt::format("max_pair_dt_s must be > 0 s (is {})", max_pair_dt_s);
  if (!PositiveFinite(max_normalised_residual))
    return fmt::format("max_normalised_residual must be > 0 (is {})", max_normalised_residual);
  if (!PositiveFinite(max_speed_mps))
    return fmt::format("max_speed_mps must be > 0 m/s (is {})", max_speed_mps);
  if (!(min_speed_mps >= 0.0 && min_speed_mps < max_speed_mps))
    return fmt::format("min_speed_mps must be in [0, max_speed_mps) (is {})", min_speed_mps);
  if (!(max_descent_mps >= 0.0 && std::isfinite(max_descent_mps)))
    return fmt::format("max_descent_mps must be >= 0 m/s (is {})", max_descent_mps);
  if (!(min_aircraft_size_m >= 0.0 && std::isfinite(min_aircraft_size_m)))
    return fmt::format("min_aircraft_size_m must be >= 0 m (is {})", min_aircraft_size_m);
  if (!PositiveFinite(min_motion_span_s))
    return fmt::format("min_motion_span_s must be > 0 s (is {})", min_motion_span_s);
  if (!PositiveFinite(max_part_distance_m))
    return fmt::format("max_part_distance_m must be > 0 m (is {})", max_part_distance_m);
  if (!(min_whole_area_ratio >= 1.0 && std::isfinite(min_whole_area_ratio)))
    return fmt::format("min_whole_area_ratio must be >= 1 (is {})", min_whole_area_ratio);
  if (!(forget_s > 0.0 && forget_s <= kMaxHorizonS))
    return fmt::format("forget_s must be in (0, {}] s (is {})", kMaxHorizonS, forget_s);
  if (!(history_s >= min_motion_span_s && history_s >= max_pair_dt_s && history_s <= kMaxHorizonS))
    return fmt::format(
        "history_s must be at least min_motion_span_s and max_pair_dt_s, at most {} s (is {})",
        kMaxHorizonS, history_s);
  return "";
}

HypothesisSelector::HypothesisSelector(std::vector<const camera::Camera*> cameras,
                                       const AssociationOptions& opts)
    : cameras_(std::move(cameras)), opts_(opts) {
  if (const std::string msg = opts_.Validate(); !msg.empty())
    throw ConfigError("hypothesis selector: " + msg);
  if (cameras_.size() < 2)
    throw ConfigError(
        fmt::format("hypothesis selector: need at least two cameras (have {})", cameras_.size()));
  for (std::size_t i = 0; i < cameras_.size(); ++i) {
    if (cameras_[i] == nullptr)
      throw ConfigError(fmt::format("hypothesis selector: camera {} is null", i));
  }
  selected_.resize(cameras_.size());
  selected_at_.resize(cameras_.size(), 0);
}

std::optional<int> HypothesisSelector::selected(int camera) const {
  if (camera < 0 || camera >= static_cast<int>(selected_.size())) return std::nullopt;
  return selected_[static_cast<std::size_t>(camera)];
}

bool HypothesisSelector::Offer(int hypothesis, const PixelMeasurement& m) {
  if (m.camera < 0 || m.camera >= static_cast<int>(cameras_.size()))
    throw InputError(
        fmt::format("hypothesis selector: measurement at {} has camera index {} (have {} cameras)",
                    FormatUtc(m.t, TimeBase::kUnixEpoch), m.camera, cameras_.size()));
  if (!m.px.allFinite())
    throw InputError(fmt::format(
        "hypothesis selector: camera {} hypothesis {} at frame {} has a non-finite pixel", m.camera,
        hypothesis, m.frame));
  if (!PositiveFinite(m.sigma_px))
    throw InputError(fmt::format(
        "hypothesis selector: camera {} hypothesis {} at frame {} has sigma_px {} (must be > 0)",
        m.camera, hypothesis, m.frame, m.sigma_px));
  if (!(m.area_px >= 0.0 && std::isfinite(m.area_px)))
    throw InputError(fmt::format(
        "hypothesis selector: camera {} hypothesis {} at frame {} has area_px {} (must be >= 0)",
        m.camera, hypothesis, m.frame, m.area_px));
  if (!(m.extent_px >= 0.0 && std::isfinite(m.extent_px)))
    throw InputError(fmt::format(
        "hypothesis selector: camera {} hypothesis {} at frame {} has extent_px {} (must be >= 0)",
        m.camera, hypothesis, m.frame, m.extent_px));
  const Key key{m.camera, hypothesis};
  if (const auto it = hypotheses_.find(key); it != hypotheses_.end() && it->second.back().t >= m.t)
    throw InputError(fmt::format(
        "hypothesis selector: camera {} hypothesis {} at frame {} is not later than its previous "
        "measurement ({:.6f} s earlier or at the same stamp)",
        m.camera, hypothesis, m.frame, ToSeconds(it->second.back().t - m.t)));

  newest_ = any_ ? std::max(newest_, m.t) : m.t;
  any_ = true;
  ++stats_.offered;
  Forget();
  hypotheses_[key].push_back({m.t, m.px, m.sigma_px, m.area_px, m.extent_px});

  std::vector<PairKey> touched;
  for (const auto& [other, samples] : hypotheses_) {
    if (other.camera != key.camera && EvaluateAgainst(key, other))
      touched.push_back(Ordered(key, other));
  }
  // Several pairs may qualify on one measurement: the best supported first.
  std::erase_if(touched, [&](const PairKey& p) { return !Qualifies(pairs_.at(p)); });
  std::stable_sort(touched.begin(), touched.end(), [&](const PairKey& x, const PairKey& y) {
    return CountConsistent(pairs_.at(x)) > CountConsistent(pairs_.at(y));
  });
  for (const PairKey& p : touched) {
    if (IsWholeOfSelection(p)) {
      part_since_ = std::min(selected_at_[static_cast<std::size_t>(p.first.camera)],
                             selected_at_[static_cast<std::size_t>(p.second.camera)]);
      for (const Key& k : {p.first, p.second}) {
        if (selected_[static_cast<std::size_t>(k.camera)] != k.id) SetSelection(k);
      }
      ++stats_.wholes;
    } else {
      Select(p);
    }
  }

  const bool pass = selected_[static_cast<std::size_t>(key.camera)] == key.id;
  ++(pass ? stats_.passed : stats_.held);
  return pass;
}

void HypothesisSelector::Forget() {
  const TimeNs oldest = newest_ - FromSeconds(opts_.history_s);
  const TimeNs ended_before = newest_ - FromSeconds(opts_.forget_s);
  for (auto it = hypotheses_.begin(); it != hypotheses_.end();) {
    if (it->second.back().t < ended_before) {
      std::optional<int>& sel = selected_[static_cast<std::size_t>(it->first.camera)];
      if (sel == it->first.id) {
        sel.reset();
        ++stats_.ended;
      }
      it = hypotheses_.erase(it);
    } else {
      // The newest sample stays: the next one brackets instants with it.
      TrimFront(it->second, oldest, 1);
      ++it;
    }
  }
  for (auto it = pairs_.begin(); it != pairs_.end();) {
    TrimFront(it->second, oldest, 0);
    const bool ended =
        !hypotheses_.contains(it->first.first) || !hypotheses_.contains(it->first.second);
    it = ended || it->second.empty() ? pairs_.erase(it) : std::next(it);
  }
}

HypothesisSelector::PairKey HypothesisSelector::Ordered(const Key& a, const Key& b) {
  return a.camera < b.camera ? PairKey{a, b} : PairKey{b, a};
}

bool HypothesisSelector::EvaluateAgainst(const Key& a, const Key& b) {
  const std::deque<Sample>& sa = hypotheses_.at(a);
  const std::deque<Sample>& sb = hypotheses_.at(b);
  const TimeNs max_dt = FromSeconds(opts_.max_pair_dt_s);
  // The pixel at t: the sample at t, or interpolated between the two around
  // t when each is within max_dt of it.
  const auto sample_at = [&](const std::deque<Sample>& s, TimeNs t) -> std::optional<Sample> {
    const auto hi =
        std::lower_bound(s.begin(), s.end(), t, [](const Sample& x, TimeNs v) { return x.t < v; });
    if (hi != s.end() && hi->t == t) return *hi;
    if (hi == s.begin() || hi == s.end()) return std::nullopt;
    const Sample& lo = *(hi - 1);
    if (t - lo.t > max_dt || hi->t - t > max_dt) return std::nullopt;
    const double w = static_cast<double>(t - lo.t) / static_cast<double>(hi->t - lo.t);
    return Sample{t, (1.0 - w) * lo.px + w * hi->px, std::max(lo.sigma_px, hi->sigma_px),
                  (1.0 - w) * lo.area_px + w * hi->area_px,
                  (1.0 - w) * lo.extent_px + w * hi->extent_px};
  };
  // a's new sample, when b's samples already bracket it (b's later frames
  // came first, or at the same stamp) ...
  bool any = false;
  const Sample& newest = sa.back();
  if (const auto pb = sample_at(sb, newest.t)) {
    Record(a, b, newest.t, newest, *pb);
    any = true;
  }
  // ... and b's samples that a's new sample and the one before bracket.
  if (sa.size() < 2) return any;
  const TimeNs previous = sa[sa.size() - 2].t;
  for (const Sample& s : sb) {
    if (s.t <= previous || s.t >= newest.t) continue;
    if (const auto pa = sample_at(sa, s.t)) {
      Record(a, b, s.t, *pa, s);
      any = true;
    }
  }
  return any;
}

void HypothesisSelector::Record(const Key& a, const Key& b, TimeNs t, const Sample& sa,
                                const Sample& sb) {
  triangulate::Options topts;
  topts.max_normalised_residual = opts_.max_normalised_residual;
  const std::vector<triangulate::View> views = {
      {cameras_[static_cast<std::size_t>(a.camera)], sa.px, sa.sigma_px, ""},
      {cameras_[static_cast<std::size_t>(b.camera)], sb.px, sb.sigma_px, ""}};
  const triangulate::Estimate e =
      triangulate::Triangulate(views, triangulate::Method::kOptimal, topts);
  Evaluation ev{t, e.ok() && e.has_covariance, e.p_enu_m, Eigen::Matrix3d::Zero(), 0.0};
  if (ev.consistent) {
    ev.information = (kSharedPixels * e.covariance_enu_m2).inverse();
    ev.extent_m =
        std::max(triangulate::SizeEstimate::ExtentM(*views[0].camera, e.p_enu_m, sa.extent_px),
                 triangulate::SizeEstimate::ExtentM(*views[1].camera, e.p_enu_m, sb.extent_px));
  }
  ++stats_.evaluations;
  if (ev.consistent) ++stats_.consistent;
  Evaluations& d = pairs_[Ordered(a, b)];
  const auto at = std::upper_bound(d.begin(), d.end(), t,
                                   [](TimeNs v, const Evaluation& x) { return v < x.t; });
  d.insert(at, std::move(ev));
}

int HypothesisSelector::CountConsistent(const Evaluations& e) const {
  const std::size_t n = std::min(e.size(), static_cast<std::size_t>(opts_.window));
  return static_cast<int>(std::count_if(e.end() - static_cast<std::ptrdiff_t>(n), e.end(),
                                        [](const Evaluation& x) { return x.consistent; }));
}

bool HypothesisSelector::InconsistentOverWindow(const Key& a, const Key& b) const {
  const auto it = pairs_.find(Ordered(a, b));
  return it != pairs_.end() && it->second.size() >= static_cast<std::size_t>(opts_.window) &&
         CountConsistent(it->second) == 0;
}

std::optional<HypothesisSelector::MotionFit> HypothesisSelector::Fit(const Evaluations& e) const {
  std::vector<const Evaluation*> pts;
  for (const Evaluation& x : e) {
    if (x.consistent) pts.push_back(&x);
  }
  if (pts.size() < 3 || ToSeconds(pts.back()->t - pts.front()->t) < opts_.min_motion_span_s)
    return std::nullopt;
  // p(t) = p0 + v (t - t_ref), weighted by each point's inverse covariance.
  MotionFit fit;
  fit.t_ref = pts.front()->t;
  Eigen::Matrix<double, 6, 6> normal = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> rhs = Eigen::Matrix<double, 6, 1>::Zero();
  for (const Evaluation* x : pts) {
    const Eigen::Matrix3d& w = x->information;
    const double tau = ToSeconds(x->t - fit.t_ref);
    normal.block<3, 3>(0, 0) += w;
    normal.block<3, 3>(0, 3) += tau * w;
    normal.block<3, 3>(3, 3) += tau * tau * w;
    rhs.head<3>() += w * x->p_enu_m;
    rhs.tail<3>() += tau * w * x->p_enu_m;
  }
  normal.block<3, 3>(3, 0) = normal.block<3, 3>(0, 3);
  const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(normal);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return std::nullopt;
  fit.x = ldlt.solve(rhs);
  double chi2 = 0.0;
  for (const Evaluation* p : pts) {
    const Eigen::Vector3d r =
        p->p_enu_m - fit.x.head<3>() - ToSeconds(p->t - fit.t_ref) * fit.x.tail<3>();
    chi2 += r.dot(p->information * r);
  }
  // A curved or erratic path (a bird) widens the fit's own errors.
  const double scale = std::max(1.0, chi2 / static_cast<double>(3 * pts.size() - 6));
  fit.cov = scale * ldlt.solve(Eigen::Matrix<double, 6, 6>::Identity());
  return fit;
}

bool HypothesisSelector::TooSmall(const Evaluations& e) const {
  if (opts_.min_aircraft_size_m <= 0.0) return false;
  std::vector<double> extents;
  for (const Evaluation& x : e) {
    if (x.consistent && x.extent_m > 0.0) extents.push_back(x.extent_m);
  }
  if (extents.empty()) return false;
  const auto mid = extents.begin() + static_cast<std::ptrdiff_t>(extents.size() / 2);
  std::nth_element(extents.begin(), mid, extents.end());
  return *mid < opts_.min_aircraft_size_m;
}

bool HypothesisSelector::Qualifies(const Evaluations& e) const {
  if (CountConsistent(e) < opts_.min_consistent || TooSmall(e)) return false;
  const std::optional<MotionFit> fit = Fit(e);
  if (!fit) return false;
  const Eigen::Matrix3d v_cov = fit->cov.block<3, 3>(3, 3);
  const Eigen::Vector3d v = fit->x.tail<3>();
  const double speed = v.norm();
  const double speed_se =
      speed > 0.0 ? std::sqrt(v.dot(v_cov * v)) / speed : std::sqrt(v_cov.trace());
  const double climb_se = std::sqrt(v_cov(2, 2));
  return speed + kSignificance * speed_se <= opts_.max_speed_mps &&
         speed - kSignificance * speed_se >= opts_.min_speed_mps &&
         v.z() - kSignificance * climb_se >= -opts_.max_descent_mps;
}

double HypothesisSelector::MeanArea(const Key& k) const {
  const auto it = hypotheses_.find(k);
  if (it == hypotheses_.end() || it->second.empty()) return 0.0;
  double sum = 0.0;
  for (const Sample& s : it->second) sum += s.area_px;
  return sum / static_cast<double>(it->second.size());
}

bool HypothesisSelector::IsWholeOfSelection(const PairKey& pair) const {
  const auto& [a, b] = pair;
  const std::optional<int> sel_a = selected_[static_cast<std::size_t>(a.camera)];
  const std::optional<int> sel_b = selected_[static_cast<std::size_t>(b.camera)];
  if (!sel_a || !sel_b || (*sel_a == a.id && *sel_b == b.id)) return false;
  const Key part_a{a.camera, *sel_a};
  const Key part_b{b.camera, *sel_b};
  // Larger in each camera, and by the ratio in one of them.
  const double whole_a = MeanArea(a), whole_b = MeanArea(b);
  const double area_a = MeanArea(part_a), area_b = MeanArea(part_b);
  if (!(area_a > 0.0 && area_b > 0.0 && whole_a >= area_a && whole_b >= area_b)) return false;
  if (std::max(whole_a / area_a, whole_b / area_b) < opts_.min_whole_area_ratio) return false;
  // One 3-D motion, compared at the newest stamp.
  const auto part_pair = pairs_.find(Ordered(part_a, part_b));
  if (part_pair == pairs_.end()) return false;
  const std::optional<MotionFit> whole = Fit(pairs_.at(pair));
  const std::optional<MotionFit> part = Fit(part_pair->second);
  if (!whole || !part) return false;
  const auto at_newest = [&](const MotionFit& f, Eigen::Vector3d& p, Eigen::Matrix3d& p_cov) {
    const double tau = ToSeconds(newest_ - f.t_ref);
    Eigen::Matrix<double, 3, 6> j;
    j << Eigen::Matrix3d::Identity(), tau * Eigen::Matrix3d::Identity();
    p = j * f.x;
    p_cov = j * f.cov * j.transpose();
  };
  Eigen::Vector3d p_whole, p_part;
  Eigen::Matrix3d cov_whole, cov_part;
  at_newest(*whole, p_whole, cov_whole);
  at_newest(*part, p_part, cov_part);
  const double dp_se = std::sqrt((cov_whole + cov_part).trace());
  if ((p_whole - p_part).norm() > opts_.max_part_distance_m + 3.0 * dp_se) return false;
  const Eigen::Vector3d v_whole = whole->x.tail<3>(), v_part = part->x.tail<3>();
  const double dv_se =
      std::sqrt((whole->cov.block<3, 3>(3, 3) + part->cov.block<3, 3>(3, 3)).trace());
  return (v_whole - v_part).norm() <= 3.0 * dv_se + 0.1 * v_part.norm();
}

void HypothesisSelector::SetSelection(const Key& k) {
  selected_[static_cast<std::size_t>(k.camera)] = k.id;
  selected_at_[static_cast<std::size_t>(k.camera)] = newest_;
  ++stats_.selections;
}

void HypothesisSelector::Select(const PairKey& pair) {
  const auto [a, b] = pair;
  std::optional<int>& sel_a = selected_[static_cast<std::size_t>(a.camera)];
  std::optional<int>& sel_b = selected_[static_cast<std::size_t>(b.camera)];
  if (sel_a == a.id && sel_b == b.id) return;
  if (!sel_a && !sel_b) {
    // With another camera selected, a camera joins through a pair with it.
    if (std::none_of(selected_.begin(), selected_.end(),
                     [](const std::optional<int>& s) { return s.has_value(); })) {
      SetSelection(a);
      SetSelection(b);
    }
    return;
  }
  // One side is the selection: the other camera adopts its partner, or
  // replaces a wrong choice with it.
  const auto join = [&](const Key& anchor, const Key& joining, std::optional<int>& sel) {
    if (sel && !InconsistentOverWindow(anchor, {joining.camera, *sel})) return;
    if (sel) ++stats_.switches;
    SetSelection(joining);
  };
  if (sel_a == a.id) {
    join(a, b, sel_b);
  } else if (sel_b == b.id) {
    join(b, a, sel_a);
  }
}

}  // namespace deptrack::fusion
