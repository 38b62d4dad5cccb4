#pragma once
// Real image input for the landing-aid algorithms: the airport lights found
// in a night image as bright blobs and reduced to their centroids (the
// `lights` of a Frame), the reverse (a night image rendered from a Frame's
// lights, for tests and demonstrations), and image sequences on disk — a
// folder with one image file per frame and an index, frames.csv, holding
// each frame's time and the other instruments (attitude, altimeter, GPS and,
// when known, the true position).
//
// Image coordinates as in model.hpp: u right, v down, pixels, origin at the
// top-left corner, pixel centres at integer coordinates (a light at (u, v)
// lands on pixel ⌊u + ½⌋, ⌊v + ½⌋).
//
// frames.csv: one header line, then one line per frame. The header names
// exactly these columns, in any order:
//   t_s, image, psi_deg, theta_deg, phi_deg, altitude_ft,
//   gps_along_ft, gps_cross_ft, gps_height_ft,
//   true_along_ft, true_cross_ft, true_height_ft
// t_s: seconds, strictly increasing; image: the frame's image file, a name
// in the folder (no '/' or '\'; not "." or ".."); psi/theta/phi: yaw, pitch
// and roll in degrees; altitude_ft: the altimeter's height above the runway
// plane; gps_*: the GPS position in the runway frame (along-track x,
// cross-track y, height = −z), all three empty when the frame has no fix;
// true_*: the true position likewise, all three empty when unknown. Blank
// lines and lines starting with '#' are skipped.
//
// Thread-compatible: the functions keep no state.

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "deptrack/core/error.hpp"
#include "deptrack/landing/model.hpp"
#include "deptrack/landing/simulate.hpp"

namespace deptrack::landing {

// A synthetic night image: dark background, each light a Gaussian spot.
struct LightRenderOptions {
  double spot_sigma_px = 0.8;     // the spot's Gaussian σ, px (0, 20]
  double peak_gray = 230;         // the spot's peak above the background, gray levels [0, 255]
  double background_gray = 8;     // [0, 255]
  double noise_sigma_gray = 2.0;  // Gaussian sensor noise per pixel, gray levels [0, 100]
  std::uint64_t seed = 1;         // of the noise
};

// A CV_8UC1 image cam.width × cam.height: the background, plus per light a
// Gaussian spot of peak `peak_gray` centred at its (u, v) (drawn within ±4σ;
// spots add), plus the noise; rounded and saturated to [0, 255]. Lights
// whose spot lies wholly off the image, or with a non-finite coordinate,
// leave no trace. ConfigError naming the option when an option is out of
// range or the camera has no pixels.
cv::Mat RenderLights(const std::vector<Eigen::Vector2d>& uv, const CameraIntrinsics& cam,
                     const LightRenderOptions& o);

struct LightDetectOptions {
  // Pixels brighter than this (in the image's own gray levels: 0–255 for
  // 8-bit, 0–65535 for 16-bit) are lit. 0: automatic, the background level
  // plus `auto_k` times the noise σ, both measured on the image (the
  // background is the median; σ is 1.4826 × the median absolute deviation,
  // taken from the image's darker half, which the lights do not reach).
  double threshold_gray = 0;
  double auto_k = 6.0;
  // A blob of several lights (closer than a few spot widths) is split at
  // its valleys: each local maximum whose dip to the saddle toward a
  // brighter one is more than `min_dip_gray` is a light of its own (0:
  // automatic, `auto_k` noise σ, so that noise makes no lights). Lights
  // whose spots leave no dip between them — about 2 spot σ apart or closer —
  // stay one. false: one light per blob.
  bool split_peaks = true;
  double min_dip_gray = 0;
  // Lights of fewer or more pixels than these are dropped (a hot pixel, a
  // lit building).
  int min_area_px = 1;
  int max_area_px = 400;
};

// The lights of a night image: the lit pixels in 8-connected blobs
// (cv::connectedComponentsWithStats), each blob split into its lights
// (split_peaks: each pixel goes to the maximum it climbs to by steepest
// ascent, a maximum without enough of a dip to the next to the light it
// merges into); per light whose pixel count is within [min_area_px,
// max_area_px] the centroid of its pixels weighted by their brightness
// above the background. In raster order of the blobs, within a blob the
// brightest light first. Lights too close to leave a dip between their
// spots are one, at their brightness-weighted mean. Accepts 8- or 16-bit,
// 32- or 64-bit float images with 1 (gray), 3 (BGR) or 4 (BGRA) channels.
// InputError naming `source` when the image is empty, has another depth or
// channel count, or non-finite pixels; ConfigError when an option is out
// of range.
std::vector<Eigen::Vector2d> DetectLights(const cv::Mat& image, const LightDetectOptions& o,
                                          const std::string& source = "image");

// Writes `frames` as an image sequence in `dir` (created when missing):
// frame_00000.png, frame_00001.png, … (each frame's lights rendered by
// RenderLights, the noise seeded per frame from o.seed) and frames.csv.
// Every file is written atomically (files::AtomicFile), frames.csv last.
// Frames with `truth` get true_* cells (position only), frames with `gps`
// get gps_* cells. InputError naming the folder or file when it cannot be
// written; ConfigError for bad options.
void WriteImageSequence(const std::string& dir, const std::vector<Frame>& frames,
                        const CameraIntrinsics& cam, const LightRenderOptions& o);

struct SequenceReadResult {
  std::vector<Frame> frames;         // lights from DetectLights; truth: position only
  std::vector<Diagnostic> problems;  // one per skipped line
  int width = 0, height = 0;         // of the images (all the same; a differing one is skipped)
  int lines = 0;                     // data lines seen (used or skipped)
};

// Reads the sequence in `dir`. Each bad line — a wrong number of cells, a
// cell that is not a number or out of range, GPS or truth cells only partly
// filled, a time not after the previous frame's, a bad image name, an image
// file missing, unreadable, of another size than the first or unusable by
// DetectLights — is a Diagnostic naming frames.csv and the line, and is
// skipped. InputError naming the file when `dir` or frames.csv is missing,
// the header lacks a column, names one twice or names an unknown one (the
// message lists them), or no line gives a frame.
SequenceReadResult ReadImageSequence(const std::string& dir, const LightDetectOptions& o);

// The index's file name and its columns, in the order WriteImageSequence
// writes them.
inline constexpr const char* kSequenceIndexName = "frames.csv";
const std::vector<std::string>& SequenceColumns();

}  // namespace deptrack::landing
