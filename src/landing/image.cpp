// Lights in real images: rendering, blob detection, image sequences on disk
// (see the header).
#include "deptrack/landing/image.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <numbers>
#include <opencv2/core/check.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <string_view>

#include "core/numeric.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "io/cells.hpp"
#include "io/csv.hpp"

namespace deptrack::landing {
namespace fs = std::filesystem;

namespace {

// A Gaussian's σ from its median absolute deviation.
constexpr double kMadToSigma = 1.4826;

void Require(bool ok, const std::string& what) {
  if (!ok) throw ConfigError(what);
}

void CheckRenderOptions(const LightRenderOptions& o, const CameraIntrinsics& cam) {
  Require(std::isfinite(o.spot_sigma_px) && o.spot_sigma_px > 0 && o.spot_sigma_px <= 20,
          fmt::format("light rendering: spot σ {} px must be in (0, 20] px", o.spot_sigma_px));
  Require(std::isfinite(o.peak_gray) && o.peak_gray >= 0 && o.peak_gray <= 255,
          fmt::format("light rendering: peak {} must be in [0, 255] gray levels", o.peak_gray));
  Require(std::isfinite(o.background_gray) && o.background_gray >= 0 && o.background_gray <= 255,
          fmt::format("light rendering: background {} must be in [0, 255] gray levels",
                      o.background_gray));
  Require(std::isfinite(o.noise_sigma_gray) && o.noise_sigma_gray >= 0 && o.noise_sigma_gray <= 100,
          fmt::format("light rendering: noise σ {} must be in [0, 100] gray levels",
                      o.noise_sigma_gray));
  Require(cam.width >= 1 && cam.height >= 1 && cam.width <= 16384 && cam.height <= 16384,
          fmt::format("light rendering: the camera's image is {}×{} px; each side must be in "
                      "[1, 16384] px",
                      cam.width, cam.height));
}

void CheckDetectOptions(const LightDetectOptions& o) {
  Require(
      std::isfinite(o.threshold_gray) && o.threshold_gray >= 0,
      fmt::format("light detection: threshold {} must be 0 (automatic) or a positive gray level",
                  o.threshold_gray));
  Require(std::isfinite(o.auto_k) && o.auto_k > 0 && o.auto_k <= 100,
          fmt::format("light detection: automatic threshold factor {} must be in (0, 100] (noise "
                      "σ above the background)",
                      o.auto_k));
  Require(std::isfinite(o.min_dip_gray) && o.min_dip_gray >= 0,
          fmt::format("light detection: the dip between two lights {} must be 0 (automatic) or a "
                      "positive number of gray levels",
                      o.min_dip_gray));
  Require(o.min_area_px >= 1,
          fmt::format("light detection: smallest blob {} px must be at least 1 px", o.min_area_px));
  Require(o.max_area_px >= o.min_area_px,
          fmt::format("light detection: largest blob {} px must be at least the smallest ({} px)",
                      o.max_area_px, o.min_area_px));
}

// The image as one CV_32F channel of its own gray levels; `integer_levels`
// tells whether those are whole numbers (8- and 16-bit images).
cv::Mat GrayLevels(const cv::Mat& image, const std::string& source, bool* integer_levels) {
  if (image.empty())
    throw InputError(fmt::format("{}: the image is empty (no pixels; not read, or 0×0)", source));
  if (image.dims != 2)
    throw InputError(
        fmt::format("{}: the image has {} dimensions (need a 2-D image)", source, image.dims));
  const int depth = image.depth(), channels = image.channels();
  if (depth != CV_8U && depth != CV_16U && depth != CV_32F && depth != CV_64F) {
    throw InputError(fmt::format(
        "{}: unsupported pixel type {} (need 8- or 16-bit unsigned, or 32- or 64-bit float)",
        source, cv::typeToString(image.type())));
  }
  if (channels != 1 && channels != 3 && channels != 4) {
    throw InputError(fmt::format("{}: the image has {} channels (need 1 gray, 3 BGR or 4 BGRA)",
                                 source, channels));
  }
  cv::Mat src = image;
  if (depth == CV_64F || depth == CV_32F) {
    image.convertTo(src, CV_32F);
    if (!cv::checkRange(src)) {
      throw InputError(fmt::format(
          "{}: the image has non-finite pixels (NaN, infinity, or beyond float range)", source));
    }
  }
  cv::Mat gray;
  if (channels == 3) {
    cv::cvtColor(src, gray, cv::COLOR_BGR2GRAY);
  } else if (channels == 4) {
    cv::cvtColor(src, gray, cv::COLOR_BGRA2GRAY);
  } else {
    gray = src;
  }
  cv::Mat out;
  gray.convertTo(out, CV_32F);
  *integer_levels = depth == CV_8U || depth == CV_16U;
  return out;
}

// The p-quantile of `v` (reordered), as a grouped quantile: the pixels at
// one gray level are taken as spread evenly over that level's bin, as wide
// as the step to the nearer of the next lower and next higher levels
// present. An image's levels are discrete (8-bit; 16-bit scaled from fewer
// bits in steps of 4 or 257; floats scaled from integers), and the plain
// quantile of a background a level or two wide jumps by whole steps; the
// grouped one follows the distribution's spread. A level without a
// neighbour on both sides (a noiseless background) gets a bin `lone_step`
// wide.
double Quantile(std::vector<float>& v, double p, double lone_step) {
  const double n = static_cast<double>(v.size());
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(std::floor(p * n)));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  const double x = v[k];
  size_t below = 0, at = 0;
  double lower = -std::numeric_limits<double>::infinity();
  double upper = std::numeric_limits<double>::infinity();
  for (const float f : v) {
    const double y = f;
    if (y < x) {
      ++below;
      lower = std::max(lower, y);
    } else if (y > x) {
      upper = std::min(upper, y);
    } else {
      ++at;
    }
  }
  const double step =
      std::isfinite(lower) && std::isfinite(upper) ? std::min(x - lower, upper - x) : lone_step;
  const double frac =
      std::clamp((p * n - static_cast<double>(below)) / static_cast<double>(at), 0.0, 1.0);
  return x + (frac - 0.5) * step;
}

struct Background {
  double level = 0.0;
  double sigma = 0.0;
};

// The background's level (the median) and noise σ (1.4826 × the MAD, the
// MAD as the distance from the lower quartile to the median: the lights
// only brighten pixels, so the darker half is the background's alone).
Background MeasureBackground(const cv::Mat& gray, bool integer_levels) {
  std::vector<float> v;
  v.reserve(gray.total());
  for (int r = 0; r < gray.rows; ++r) {
    const float* row = gray.ptr<float>(r);
    v.insert(v.end(), row, row + gray.cols);
  }
  Background b;
  const double lone_step = integer_levels ? 1.0 : 0.0;
  b.level = Quantile(v, 0.5, lone_step);
  const double q25 = Quantile(v, 0.25, lone_step);
  b.sigma = kMadToSigma * std::max(0.0, b.level - q25);
  return b;
}

std::uint64_t SplitMix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// Numbers in frames.csv: times to the microsecond, angles to 1e-6°,
// lengths to 1e-4 ft (far below any σ here).
std::string Cell(double v, int digits) { return fmt::format("{:.{}f}", v, digits); }

std::string TripleCells(const std::optional<Eigen::Vector3d>& p) {
  if (!p) return ",,";
  return fmt::format("{},{},{}", Cell(p->x(), 4), Cell(p->y(), 4), Cell(-p->z(), 4));
}

// Plausible ranges of the CSV's numbers.
constexpr double kMaxAbsTimeS = 1e9;
constexpr double kMaxAbsPositionFt = 1e6;
constexpr double kMinHeightFt = -1000.0, kMaxHeightFt = 100000.0;

// One light of a blob: sums over its pixels, relative to the blob's box.
struct Spot {
  int area = 0;
  double weight = 0.0, su = 0.0, sv = 0.0;  // brightness above the background, and its moments
  double u = 0.0, v = 0.0;                  // plain sums of the coordinates
};

// The lights of one blob (the pixels of `labels` equal to `label`, in the
// blob's bounding box). Each pixel belongs to the local maximum it climbs to
// by steepest ascent; a maximum is a light of its own when the dip from it
// to the saddle where it meets a brighter one's pixels is more than
// `min_dip` (the elder rule of persistence: flooding from the top, the
// region of the lower peak dies where two meet), otherwise its pixels go to
// the light it merged into. min_dip < 0: the whole blob is one light.
void SplitBlob(const cv::Mat& gray, const cv::Mat& labels, int label, double background,
               double min_dip, std::vector<Spot>& spots) {
  spots.clear();
  const int w = gray.cols, h = gray.rows;
  std::vector<int> pixels;  // in the box, y * w + x
  std::vector<float> value;
  for (int y = 0; y < h; ++y) {
    const int* lab = labels.ptr<int>(y);
    const float* g = gray.ptr<float>(y);
    for (int x = 0; x < w; ++x) {
      if (lab[x] != label) continue;
      pixels.push_back(y * w + x);
      value.push_back(g[x]);
    }
  }
  const auto add = [&](Spot& sp, int p, float v) {
    const int x = p % w, y = p / w;
    const double wt = std::max(0.0, static_cast<double>(v) - background);
    ++sp.area;
    sp.weight += wt;
    sp.su += wt * x;
    sp.sv += wt * y;
    sp.u += x;
    sp.v += y;
  };
  const size_t n = pixels.size();
  if (min_dip < 0 || n <= 1) {
    spots.emplace_back();
    for (size_t k = 0; k < n; ++k) add(spots.back(), pixels[k], value[k]);
    return;
  }
  // The pixels from the brightest down (ties in raster order): rank 0 first.
  std::vector<int> order(n);
  for (size_t k = 0; k < n; ++k) order[k] = static_cast<int>(k);
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    const float va = value[static_cast<size_t>(a)], vb = value[static_cast<size_t>(b)];
    return va != vb ? va > vb : pixels[static_cast<size_t>(a)] < pixels[static_cast<size_t>(b)];
  });
  std::vector<int> rank_at(static_cast<size_t>(w) * static_cast<size_t>(h), -1);
  std::vector<float> v(n);
  std::vector<int> at(n);
  for (size_t r = 0; r < n; ++r) {
    const size_t k = static_cast<size_t>(order[r]);
    rank_at[static_cast<size_t>(pixels[k])] = static_cast<int>(r);
    v[r] = value[k];
    at[r] = pixels[k];
  }
  // Per rank: the brightest 8-neighbour brighter than it (itself at a maximum).
  std::vector<int> up(n);
  std::vector<int> neighbours;
  const auto brighter_neighbours = [&](int r) {
    neighbours.clear();
    const int x = at[static_cast<size_t>(r)] % w, y = at[static_cast<size_t>(r)] / w;
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        const int xx = x + dx, yy = y + dy;
        if ((dx == 0 && dy == 0) || xx < 0 || yy < 0 || xx >= w || yy >= h) continue;
        const int q = rank_at[static_cast<size_t>(yy * w + xx)];
        if (q >= 0 && q < r) neighbours.push_back(q);
      }
    }
  };
  // Flooding from the top: union-find whose roots are the regions' peaks.
  std::vector<int> parent(n), tree_parent(n, -1);
  std::vector<char> significant(n, 0);
  const auto find = [&](int r) {
    int root = r;
    while (parent[static_cast<size_t>(root)] != root) root = parent[static_cast<size_t>(root)];
    while (parent[static_cast<size_t>(r)] != root) {
      const int next = parent[static_cast<size_t>(r)];
      parent[static_cast<size_t>(r)] = root;
      r = next;
    }
    return root;
  };
  std::vector<int> roots;
  for (int r = 0; r < static_cast<int>(n); ++r) {
    const size_t ur = static_cast<size_t>(r);
    brighter_neighbours(r);
    parent[ur] = r;
    if (neighbours.empty()) {
      up[ur] = r;  // a local maximum: a new region
      continue;
    }
    up[ur] = *std::min_element(neighbours.begin(), neighbours.end());
    roots.clear();
    for (const int q : neighbours) roots.push_back(find(q));
    std::sort(roots.begin(), roots.end());
    roots.erase(std::unique(roots.begin(), roots.end()), roots.end());
    const int elder = roots.front();  // the brightest peak
    parent[ur] = elder;
    for (size_t j = 1; j < roots.size(); ++j) {
      const size_t younger = static_cast<size_t>(roots[j]);
      parent[younger] = elder;
      tree_parent[younger] = elder;
      significant[younger] = v[younger] - v[ur] > min_dip;
    }
  }
  significant[0] = 1;  // the blob's brightest pixel
  // The light of each maximum: itself when significant, else the one its
  // region merged into, and so on up.
  std::vector<int> spot_of(n, -1);
  const auto owner = [&](int m) {
    while (!significant[static_cast<size_t>(m)]) m = tree_parent[static_cast<size_t>(m)];
    return m;
  };
  std::vector<int> light_of(n);  // up[r] < r: the brighter ones are known first
  for (int r = 0; r < static_cast<int>(n); ++r) {
    const size_t ur = static_cast<size_t>(r);
    light_of[ur] = up[ur] == r ? owner(r) : light_of[static_cast<size_t>(up[ur])];
    const size_t peak = static_cast<size_t>(light_of[ur]);
    if (spot_of[peak] < 0) {
      spot_of[peak] = static_cast<int>(spots.size());
      spots.emplace_back();
    }
    add(spots[static_cast<size_t>(spot_of[peak])], at[static_cast<size_t>(r)],
        v[static_cast<size_t>(r)]);
  }
}

}  // namespace

const std::vector<std::string>& SequenceColumns() {
  static const std::vector<std::string> k = {"t_s",           "image",         "psi_deg",
                                             "theta_deg",     "phi_deg",       "altitude_ft",
                                             "gps_along_ft",  "gps_cross_ft",  "gps_height_ft",
                                             "true_along_ft", "true_cross_ft", "true_height_ft"};
  return k;
}

cv::Mat RenderLights(const std::vector<Eigen::Vector2d>& uv, const CameraIntrinsics& cam,
                     const LightRenderOptions& o) {
  CheckRenderOptions(o, cam);
  cv::Mat acc(cam.height, cam.width, CV_32F, cv::Scalar(o.background_gray));
  const double sigma = o.spot_sigma_px;
  const int reach = static_cast<int>(std::ceil(4.0 * sigma));
  const double inv2s2 = 1.0 / (2.0 * sigma * sigma);
  std::vector<float> eu(static_cast<size_t>(2 * reach + 1)), ev(eu.size());
  for (const Eigen::Vector2d& p : uv) {
    if (!p.allFinite()) continue;
    const double nu = std::floor(p.x() + 0.5), nv = std::floor(p.y() + 0.5);
    if (nu < -reach || nv < -reach || nu > cam.width - 1 + reach || nv > cam.height - 1 + reach)
      continue;
    const int iu = static_cast<int>(nu), iv = static_cast<int>(nv);
    const int u0 = std::max(0, iu - reach), u1 = std::min(cam.width - 1, iu + reach);
    const int v0 = std::max(0, iv - reach), v1 = std::min(cam.height - 1, iv + reach);
    for (int u = u0; u <= u1; ++u) {
      const double d = u - p.x();
      eu[static_cast<size_t>(u - u0)] = static_cast<float>(std::exp(-d * d * inv2s2));
    }
    for (int v = v0; v <= v1; ++v) {
      const double d = v - p.y();
      ev[static_cast<size_t>(v - v0)] = static_cast<float>(o.peak_gray * std::exp(-d * d * inv2s2));
    }
    for (int v = v0; v <= v1; ++v) {
      float* row = acc.ptr<float>(v);
      const float a = ev[static_cast<size_t>(v - v0)];
      for (int u = u0; u <= u1; ++u) row[u] += a * eu[static_cast<size_t>(u - u0)];
    }
  }
  if (o.noise_sigma_gray > 0) {
    cv::Mat noise(acc.size(), CV_32F);
    cv::RNG rng(o.seed);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, o.noise_sigma_gray);
    acc += noise;
  }
  cv::Mat out;
  acc.convertTo(out, CV_8U);  // rounds and saturates to [0, 255]
  return out;
}

std::vector<Eigen::Vector2d> DetectLights(const cv::Mat& image, const LightDetectOptions& o,
                                          const std::string& source) {
  CheckDetectOptions(o);
  bool integer_levels = false;
  const cv::Mat gray = GrayLevels(image, source, &integer_levels);
  const Background bg = MeasureBackground(gray, integer_levels);
  const double threshold = o.threshold_gray > 0 ? o.threshold_gray : bg.level + o.auto_k * bg.sigma;
  const double min_dip = o.min_dip_gray > 0 ? o.min_dip_gray : o.auto_k * bg.sigma;
  cv::Mat lit;
  cv::compare(gray, threshold, lit, cv::CMP_GT);
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(lit, labels, stats, centroids, 8, CV_32S);
  std::vector<Eigen::Vector2d> out;
  std::vector<Spot> spots;
  for (int i = 1; i < n; ++i) {
    const cv::Rect box(stats.at<int>(i, cv::CC_STAT_LEFT), stats.at<int>(i, cv::CC_STAT_TOP),
                       stats.at<int>(i, cv::CC_STAT_WIDTH), stats.at<int>(i, cv::CC_STAT_HEIGHT));
    SplitBlob(gray(box), labels(box), i, bg.level, o.split_peaks ? min_dip : -1.0, spots);
    for (const Spot& sp : spots) {
      if (sp.area < o.min_area_px || sp.area > o.max_area_px) continue;
      if (sp.weight > 0) {
        out.emplace_back(box.x + sp.su / sp.weight, box.y + sp.sv / sp.weight);
      } else {
        // A fixed threshold below the background: the plain centroid.
        out.emplace_back(box.x + sp.u / sp.area, box.y + sp.v / sp.area);
      }
    }
  }
  return out;
}

void WriteImageSequence(const std::string& dir, const std::vector<Frame>& frames,
                        const CameraIntrinsics& cam, const LightRenderOptions& o) {
  CheckRenderOptions(o, cam);
  // Refuse what the reader would refuse, before anything is written.
  for (size_t k = 0; k < frames.size(); ++k) {
    const Frame& f = frames[k];
    const bool finite = std::isfinite(f.t_s) && std::isfinite(f.psi) && std::isfinite(f.theta) &&
                        std::isfinite(f.phi) && std::isfinite(f.altitude_ft) &&
                        (!f.gps || f.gps->allFinite()) && (!f.truth || f.truth->pos.allFinite());
    if (!finite)
      throw InputError(
          fmt::format("{}: frame {} (t = {} s) has a non-finite time, attitude, "
                      "altitude, GPS or true position",
                      dir, k, f.t_s));
    if (k > 0 && !(f.t_s > frames[k - 1].t_s))
      throw InputError(fmt::format("{}: frame {}'s time {} s is not after frame {}'s ({} s)", dir,
                                   k, f.t_s, k - 1, frames[k - 1].t_s));
  }
  files::EnsureWritableDirectory(dir, "image sequence folder");
  std::string csv;
  for (const std::string& c : SequenceColumns()) csv += (csv.empty() ? "" : ",") + c;
  csv += "\n";
  for (size_t k = 0; k < frames.size(); ++k) {
    const Frame& f = frames[k];
    LightRenderOptions fo = o;
    fo.seed = SplitMix64(o.seed ^ SplitMix64(static_cast<std::uint64_t>(k)));
    const cv::Mat img = RenderLights(f.lights, cam, fo);
    const std::string name = fmt::format("frame_{:05d}.png", k);
    const std::string path = (fs::path(dir) / name).string();
    files::AtomicFile file(path);
    bool written = false;
    try {
      written = cv::imwrite(file.temp_path(), img);
    } catch (const cv::Exception& e) {
      throw InputError(fmt::format("{}: cannot write the image ({})", path, e.what()));
    }
    if (!written)
      throw InputError(
          fmt::format("{}: cannot write the image (the PNG encoder failed; is the "
                      "disk full?)",
                      path));
    file.Commit();
    csv += fmt::format(
        "{},{},{},{},{},{},{},{}\n", Cell(f.t_s, 6), name, Cell(f.psi / kRadPerDeg, 6),
        Cell(f.theta / kRadPerDeg, 6), Cell(f.phi / kRadPerDeg, 6), Cell(f.altitude_ft, 4),
        TripleCells(f.gps),
        TripleCells(f.truth ? std::optional<Eigen::Vector3d>(f.truth->pos) : std::nullopt));
  }
  files::WriteFileAtomically((fs::path(dir) / kSequenceIndexName).string(), csv);
}

SequenceReadResult ReadImageSequence(const std::string& dir, const LightDetectOptions& o) {
  namespace csv = io::csv;
  namespace cells = io::cells;
  CheckDetectOptions(o);
  std::error_code ec;
  const fs::file_status st = fs::status(dir, ec);
  if (!fs::exists(st))
    throw InputError(
        fmt::format("{}: no such folder (an image sequence is a folder holding {} "
                    "and the images)",
                    dir, kSequenceIndexName));
  if (!fs::is_directory(st))
    throw InputError(
        fmt::format("{}: is not a folder (an image sequence is a folder holding {} "
                    "and the images)",
                    dir, kSequenceIndexName));
  const std::string index = (fs::path(dir) / kSequenceIndexName).string();
  const std::vector<std::string> lines =
      cells::TextLines(files::ReadTextFile(index, "image sequence index", files::kMaxTableBytes));
  const std::vector<std::string>& names = SequenceColumns();
  std::string expected;
  for (const std::string& c : names) expected += (expected.empty() ? "" : ",") + c;

  size_t first = 0;
  while (first < lines.size() && csv::IsBlankOrComment(lines[first])) ++first;
  if (first == lines.size())
    throw InputError(
        fmt::format("{}: empty file (no header line; expected the columns {})", index, expected));
  const std::vector<std::string_view> header = csv::Split(lines[first]);
  const int header_line = static_cast<int>(first + 1);
  {
    std::string unknown, twice, missing;
    for (size_t i = 0; i < header.size(); ++i) {
      const std::string_view h = header[i];
      const auto quoted = fmt::format("'{}'", h);
      if (std::find(names.begin(), names.end(), h) == names.end()) {
        unknown += (unknown.empty() ? "" : ", ") + quoted;
      } else if (std::find(header.begin(), header.begin() + static_cast<std::ptrdiff_t>(i), h) !=
                 header.begin() + static_cast<std::ptrdiff_t>(i)) {
        twice += (twice.empty() ? "" : ", ") + quoted;
      }
    }
    for (const std::string& c : names)
      if (csv::Column(header, c) < 0) missing += (missing.empty() ? "" : ", ") + c;
    if (!unknown.empty())
      throw InputError(fmt::format("{}:{}: unknown column(s) {} (the columns are {})", index,
                                   header_line, unknown, expected));
    if (!twice.empty())
      throw InputError(
          fmt::format("{}:{}: column(s) {} named twice in the header", index, header_line, twice));
    if (!missing.empty())
      throw InputError(
          fmt::format("{}:{}: missing column(s) {} (the columns are {}; the gps_* "
                      "and true_* cells may be left empty)",
                      index, header_line, missing, expected));
  }
  const auto col = [&](std::string_view n) { return csv::Column(header, n); };
  const int c_t = col("t_s"), c_image = col("image"), c_psi = col("psi_deg"),
            c_theta = col("theta_deg"), c_phi = col("phi_deg"), c_alt = col("altitude_ft");
  const int c_gps[3] = {col("gps_along_ft"), col("gps_cross_ft"), col("gps_height_ft")};
  const int c_true[3] = {col("true_along_ft"), col("true_cross_ft"), col("true_height_ft")};

  SequenceReadResult result;
  std::optional<double> last_t;
  for (size_t i = first + 1; i < lines.size(); ++i) {
    if (csv::IsBlankOrComment(lines[i])) continue;
    const int line_no = static_cast<int>(i + 1);
    ++result.lines;
    const auto reject = [&](std::string msg) {
      result.problems.push_back({index, line_no, std::move(msg)});
    };
    const std::vector<std::string_view> row = csv::Split(lines[i]);
    if (row.size() != header.size()) {
      reject(fmt::format("{} cells, the header has {} (line skipped)", row.size(), header.size()));
      continue;
    }
    std::string error;
    bool ok = true;
    const auto number = [&](int c, double lo, double hi, std::string_view unit) {
      if (!ok) return 0.0;
      const std::string_view name = header[static_cast<size_t>(c)];
      if (row[static_cast<size_t>(c)].empty()) {
        error = fmt::format("{} is empty", cells::ColumnName(c, name));
        ok = false;
        return 0.0;
      }
      const std::optional<double> v = cells::Number(row, c, name, lo, hi, unit, &error);
      ok = v.has_value();
      return v.value_or(0.0);
    };
    // Three cells filled together or left empty together.
    const auto triple = [&](const int(&c)[3]) -> std::optional<Eigen::Vector3d> {
      if (!ok) return std::nullopt;
      int filled = 0;
      for (int k = 0; k < 3; ++k) filled += !row[static_cast<size_t>(c[k])].empty();
      if (filled == 0) return std::nullopt;
      if (filled < 3) {
        error = fmt::format("{}, {}, {}: fill all three or leave all three empty",
                            header[static_cast<size_t>(c[0])], header[static_cast<size_t>(c[1])],
                            header[static_cast<size_t>(c[2])]);
        ok = false;
        return std::nullopt;
      }
      const double x = number(c[0], -kMaxAbsPositionFt, kMaxAbsPositionFt, "ft");
      const double y = number(c[1], -kMaxAbsPositionFt, kMaxAbsPositionFt, "ft");
      const double h = number(c[2], kMinHeightFt, kMaxHeightFt, "ft");
      if (!ok) return std::nullopt;
      return Eigen::Vector3d(x, y, -h);
    };
    Frame f;
    f.t_s = number(c_t, -kMaxAbsTimeS, kMaxAbsTimeS, "s");
    f.psi = number(c_psi, -360, 360, "degrees") * kRadPerDeg;
    f.theta = number(c_theta, -90, 90, "degrees") * kRadPerDeg;
    f.phi = number(c_phi, -180, 180, "degrees") * kRadPerDeg;
    f.altitude_ft = number(c_alt, kMinHeightFt, kMaxHeightFt, "ft");
    f.gps = triple(c_gps);
    const std::optional<Eigen::Vector3d> truth = triple(c_true);
    if (!ok) {
      reject(error + " (line skipped)");
      continue;
    }
    if (last_t && !(f.t_s > *last_t)) {
      reject(
          fmt::format("t_s {} s is not after the previous frame's {} s (times must increase; "
                      "line skipped)",
                      row[static_cast<size_t>(c_t)], *last_t));
      continue;
    }
    const std::string name(row[static_cast<size_t>(c_image)]);
    if (name.empty() || name == "." || name == ".." ||
        name.find_first_of("/\\") != std::string::npos || name.find('\0') != std::string::npos) {
      reject(
          fmt::format("image '{}': give the name of a file in the sequence's folder (not "
                      "empty, no '/' or '\\', not '.' or '..'; line skipped)",
                      name));
      continue;
    }
    const std::string path = (fs::path(dir) / name).string();
    const fs::file_status ist = fs::status(path, ec);
    if (!fs::exists(ist)) {
      reject(fmt::format("image '{}' not found in {} (line skipped)", name, dir));
      continue;
    }
    if (!fs::is_regular_file(ist)) {
      reject(fmt::format("image '{}' is not a regular file (line skipped)", name));
      continue;
    }
    cv::Mat img;
    try {
      img = cv::imread(path, cv::IMREAD_UNCHANGED);
    } catch (const cv::Exception&) {
      img = cv::Mat();
    }
    if (img.empty()) {
      reject(
          fmt::format("image '{}' cannot be read (not an image file, damaged, or a format "
                      "OpenCV cannot decode; line skipped)",
                      name));
      continue;
    }
    if (result.width > 0 && (img.cols != result.width || img.rows != result.height)) {
      reject(
          fmt::format("image '{}' is {}×{} px, the sequence's first image is {}×{} px (line "
                      "skipped)",
                      name, img.cols, img.rows, result.width, result.height));
      continue;
    }
    try {
      f.lights = DetectLights(img, o, name);
    } catch (const ConfigError&) {
      throw;
    } catch (const InputError& e) {
      reject(fmt::format("{} (line skipped)", e.what()));
      continue;
    }
    if (truth) {
      TrueState t;
      t.pos = *truth;
      f.truth = t;
    }
    result.width = img.cols;
    result.height = img.rows;
    last_t = f.t_s;
    result.frames.push_back(std::move(f));
  }
  if (result.frames.empty()) {
    throw InputError(fmt::format(
        "{}: no usable frame ({} data line(s){})", index, result.lines,
        result.problems.empty()
            ? std::string()
            : fmt::format(", all skipped; the first: line {}: {}", result.problems.front().line,
                          result.problems.front().message)));
  }
  return result;
}

}  // namespace deptrack::landing
