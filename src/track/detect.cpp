// The tracker's image stages inside one window: difference, threshold band,
// open/close, connected components, merging of nearby components into one
// blob, and centroids. Only the window's pixels are touched, so the cost
// follows the window, not the frame.

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "deptrack/track/tracker.hpp"

namespace deptrack::track {
namespace {

int Find(std::vector<int>& parent, int i) {
  while (parent[i] != i) {
    parent[i] = parent[parent[i]];
    i = parent[i];
  }
  return i;
}

// Gap between two inclusive boxes along the worse axis (0 when they touch or
// overlap): two components are one blob when both gaps are small.
int BoxGap(int a0, int a1, int b0, int b1) { return std::max({0, b0 - a1 - 1, a0 - b1 - 1}); }

// Beyond this many components the window is clutter, not an aircraft; the
// quadratic merge is skipped so that the cost stays bounded.
constexpr std::size_t kMaxMergeComponents = 256;

// A cluster this single-signed is one lobe of a moving blob.
constexpr double kLobeBalance = 0.5;
// The two lobes of a rigid translation have equal areas; noise, the
// threshold and the image border make them differ, but not by this much.
constexpr double kLobeAreaRatio = 1.8;
// ... and their boxes differ by at most this many pixels plus this fraction.
constexpr int kLobeBoxSlackPx = 2;
constexpr double kLobeBoxSlack = 0.2;

}  // namespace

// Accumulates every component into the root of its set (roots keep their
// own sums; a component that is no longer a root is left as it was, as only
// roots are read).
void BlobDetector::MergeIntoRoots() {
  for (std::size_t i = 0; i < components_.size(); ++i) {
    const int r = Find(parent_, static_cast<int>(i));
    Component& c = components_[i];
    if (r == static_cast<int>(i) || c.merged) continue;
    Component& root = components_[r];
    const double total = root.area + c.area;
    root.cx = (root.cx * root.area + c.cx * c.area) / total;
    root.cy = (root.cy * root.area + c.cy * c.area) / total;
    root.area = total;
    root.sum_w += c.sum_w;
    root.sum_wx += c.sum_wx;
    root.sum_wy += c.sum_wy;
    root.sum_signed += c.sum_signed;
    root.sum_abs += c.sum_abs;
    root.x0 = std::min(root.x0, c.x0);
    root.y0 = std::min(root.y0, c.y0);
    root.x1 = std::max(root.x1, c.x1);
    root.y1 = std::max(root.y1, c.y1);
    c.merged = true;
  }
}

const BlobDetector::Result& BlobDetector::Detect(const cv::Mat& newer, const cv::Mat& older,
                                                 const cv::Rect& window, double offset_gray,
                                                 double lobe_pair_max_px) {
  result_.blobs.clear();
  result_.changed_fraction = 0.0;
  if (window.width <= 0 || window.height <= 0) return result_;
  const cv::Mat a = newer(window);
  const cv::Mat b = older(window);

  // |newer − (older + offset)|: the offset removes a small global brightness
  // change (auto exposure, a thin cloud) between the two frames.
  const int offset = static_cast<int>(std::lround(offset_gray));
  if (offset > 0) {
    cv::add(b, cv::Scalar(offset), shifted_);
    cv::absdiff(a, shifted_, diff_);
  } else if (offset < 0) {
    cv::subtract(b, cv::Scalar(-offset), shifted_);
    cv::absdiff(a, shifted_, diff_);
  } else {
    cv::absdiff(a, b, diff_);
  }
  cv::inRange(diff_, cv::Scalar(opts_.diff_low_gray), cv::Scalar(opts_.diff_high_gray), mask_);
  const int changed = cv::countNonZero(mask_);
  result_.changed_fraction = static_cast<double>(changed) / (window.width * window.height);
  if (changed == 0) return result_;

  if (opts_.open) {
    if (open_kernel_.empty()) {
      open_kernel_ =
          cv::getStructuringElement(cv::MORPH_RECT, {opts_.open_kernel_px, opts_.open_kernel_px});
    }
    cv::morphologyEx(mask_, mask_, cv::MORPH_OPEN, open_kernel_);
  }
  if (opts_.close) {
    if (close_kernel_.empty()) {
      close_kernel_ =
          cv::getStructuringElement(cv::MORPH_RECT, {opts_.close_kernel_px, opts_.close_kernel_px});
    }
    cv::morphologyEx(mask_, mask_, cv::MORPH_CLOSE, close_kernel_);
  }

  const int n = cv::connectedComponentsWithStats(mask_, labels_, stats_, centroids_, 8, CV_32S);
  if (n <= 1) return result_;
  components_.assign(static_cast<std::size_t>(n - 1), Component{});
  for (int l = 1; l < n; ++l) {
    Component& c = components_[l - 1];
    c.area = stats_.at<int>(l, cv::CC_STAT_AREA);
    c.x0 = stats_.at<int>(l, cv::CC_STAT_LEFT);
    c.y0 = stats_.at<int>(l, cv::CC_STAT_TOP);
    c.x1 = c.x0 + stats_.at<int>(l, cv::CC_STAT_WIDTH) - 1;
    c.y1 = c.y0 + stats_.at<int>(l, cv::CC_STAT_HEIGHT) - 1;
    c.cx = centroids_.at<double>(l, 0);
    c.cy = centroids_.at<double>(l, 1);
  }
  // Per component: the |diff|-weighted sums for the intensity centroid, and
  // the signed difference for the lobe balance. Each component's own box is
  // scanned, so the cost follows the blobs, not the window.
  const cv::Mat& b_used = offset != 0 ? shifted_ : b;
  const double low = opts_.diff_low_gray - 1;
  for (int l = 1; l < n; ++l) {
    Component& c = components_[l - 1];
    for (int y = c.y0; y <= c.y1; ++y) {
      const int* lrow = labels_.ptr<int>(y);
      const uchar* drow = diff_.ptr<uchar>(y);
      const uchar* arow = a.ptr<uchar>(y);
      const uchar* brow = b_used.ptr<uchar>(y);
      for (int x = c.x0; x <= c.x1; ++x) {
        if (lrow[x] != l) continue;
        // Weight by the difference above the threshold: a pixel that noise
        // just pushed over the threshold adds almost nothing, so the centroid
        // does not jump when it flickers in and out.
        const double w = std::max(0.0, drow[x] - low);
        c.sum_w += w;
        c.sum_wx += w * x;
        c.sum_wy += w * y;
        c.sum_signed += static_cast<double>(arow[x]) - static_cast<double>(brow[x]);
        c.sum_abs += drow[x];
      }
    }
  }

  // 1. Fragments: components whose boxes are within merge_gap_px are one.
  const std::size_t m = components_.size();
  parent_.resize(m);
  for (std::size_t i = 0; i < m; ++i) parent_[i] = static_cast<int>(i);
  if (m <= kMaxMergeComponents) {
    const int gap = static_cast<int>(std::floor(opts_.merge_gap_px));
    for (std::size_t i = 0; i < m; ++i) {
      for (std::size_t j = i + 1; j < m; ++j) {
        const Component& p = components_[i];
        const Component& q = components_[j];
        if (BoxGap(p.x0, p.x1, q.x0, q.x1) <= gap && BoxGap(p.y0, p.y1, q.y0, q.y1) <= gap) {
          parent_[Find(parent_, static_cast<int>(i))] = Find(parent_, static_cast<int>(j));
        }
      }
    }
  }
  MergeIntoRoots();

  // 2. Lobes: a translating blob leaves two lobes of opposite sign (where it
  // was and where it is now), at its two ends along the motion, apart by up
  // to the blob's length. For a centrally symmetric blob (an aircraft seen
  // from the side or behind, nearly) one lobe is the other mirrored through
  // the midpoint: equal areas and equal boxes. Single-signed clusters are
  // paired with the opposite-signed cluster that is nearest and most alike,
  // so the blob's centroid is the midpoint of both positions; a bird's lobe
  // (another size) does not pair with an aircraft's.
  roots_.clear();
  for (std::size_t i = 0; i < m; ++i) {
    if (Find(parent_, static_cast<int>(i)) == static_cast<int>(i))
      roots_.push_back(static_cast<int>(i));
  }
  if (roots_.size() <= kMaxMergeComponents) {
    pairs_.clear();
    for (int i : roots_) {
      const Component& p = components_[i];
      if (p.Balance() <= kLobeBalance) continue;
      for (int j : roots_) {
        const Component& q = components_[j];
        if (q.Balance() >= -kLobeBalance) continue;
        const double d = std::hypot(p.Cx(opts_.centroid) - q.Cx(opts_.centroid),
                                    p.Cy(opts_.centroid) - q.Cy(opts_.centroid));
        if (d > lobe_pair_max_px) continue;
        const double ratio = std::max(p.area, q.area) / std::min(p.area, q.area);
        if (ratio > kLobeAreaRatio) continue;
        const int pw = p.x1 - p.x0 + 1, ph = p.y1 - p.y0 + 1;
        const int qw = q.x1 - q.x0 + 1, qh = q.y1 - q.y0 + 1;
        const int dw = std::abs(pw - qw), dh = std::abs(ph - qh);
        if (dw > kLobeBoxSlackPx + kLobeBoxSlack * std::max(pw, qw) ||
            dh > kLobeBoxSlackPx + kLobeBoxSlack * std::max(ph, qh)) {
          continue;
        }
        // Nearest first, a pixel of distance per pixel of box mismatch and
        // per 10 % of area mismatch.
        pairs_.push_back({d + dw + dh + 10.0 * (ratio - 1.0), i, j});
      }
    }
    std::sort(pairs_.begin(), pairs_.end(),
              [](const LobePair& p, const LobePair& q) { return p.distance < q.distance; });
    paired_.assign(m, 0);
    for (const LobePair& pr : pairs_) {
      if (paired_[pr.a] || paired_[pr.b]) continue;  // each lobe has one partner
      paired_[pr.a] = paired_[pr.b] = 1;
      parent_[pr.b] = pr.a;
    }
    MergeIntoRoots();
  }

  for (std::size_t i = 0; i < m; ++i) {
    if (Find(parent_, static_cast<int>(i)) != static_cast<int>(i)) continue;
    const Component& c = components_[i];
    Blob blob;
    blob.px = {window.x + c.Cx(opts_.centroid), window.y + c.Cy(opts_.centroid)};
    if (opts_.centroid == CentroidMode::kIntensity) {
      // The opening trims the thin lobes of a slow blob by whole pixels,
      // differently at each sub-pixel phase. The centroid is therefore taken
      // over the difference itself in the blob's box grown by the kernel:
      // the mask only says where the blob is, the weights say where its
      // pixels are.
      const int grow = opts_.open ? opts_.open_kernel_px / 2 + 1 : 1;
      const int x0 = std::max(0, c.x0 - grow), x1 = std::min(diff_.cols - 1, c.x1 + grow);
      const int y0 = std::max(0, c.y0 - grow), y1 = std::min(diff_.rows - 1, c.y1 + grow);
      double sw = 0, sx = 0, sy = 0;
      for (int y = y0; y <= y1; ++y) {
        const uchar* drow = diff_.ptr<uchar>(y);
        for (int x = x0; x <= x1; ++x) {
          const double w = std::max(0.0, drow[x] - low);
          sw += w;
          sx += w * x;
          sy += w * y;
        }
      }
      if (sw > 0) blob.px = {window.x + sx / sw, window.y + sy / sw};
    }
    blob.area_px = c.area;
    blob.balance = c.Balance();
    blob.bbox = {window.x + c.x0, window.y + c.y0, c.x1 - c.x0 + 1, c.y1 - c.y0 + 1};
    result_.blobs.push_back(blob);
  }
  return result_;
}

}  // namespace deptrack::track
