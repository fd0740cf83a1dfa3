#include "stereodist/synth/textures.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include "stereodist/base/files.h"

#ifndef STEREODIST_CASCADE_DIR
#define STEREODIST_CASCADE_DIR "/usr/share/opencv4/haarcascades"
#endif
#ifndef STEREODIST_SOURCE_DIR
#define STEREODIST_SOURCE_DIR "."
#endif

namespace stereodist::synth {

namespace fs = std::filesystem;

cv::Mat MakeProceduralTexture(int width, int height, uint64_t seed, double contrast) {
  cv::RNG rng(seed ? seed : 1);
  // Octaves of value noise, built coarse to fine: at each level the sum so far is upsampled
  // 2x (bicubic) and fresh, slightly smoothed white noise is added, with an amplitude that
  // grows slowly with scale (a pinkish spectrum keeps fine detail visible). Detail therefore
  // spans 2 px up to the whole texture. Chroma only gets the coarser octaves.
  int levels = 0;
  while ((std::max(width, height) >> levels) > 4) ++levels;
  cv::Mat lum, chroma;
  for (int l = levels; l >= 0; --l) {
    const cv::Size size((width + (1 << l) - 1) >> l, (height + (1 << l) - 1) >> l);
    cv::Mat n(size, CV_32F);
    rng.fill(n, cv::RNG::NORMAL, 0.0, std::pow(std::ldexp(2.0, l), 0.35));
    cv::GaussianBlur(n, n, cv::Size(0, 0), 0.6);
    if (lum.empty()) {
      lum = n;
    } else {
      cv::resize(lum, lum, size, 0, 0, cv::INTER_CUBIC);
      lum += n;
    }
    if (l >= 3) {
      cv::Mat nc(size, CV_32FC3);
      rng.fill(nc, cv::RNG::NORMAL, 0.0, 1.0);
      if (chroma.empty()) {
        chroma = nc;
      } else {
        cv::resize(chroma, chroma, size, 0, 0, cv::INTER_CUBIC);
        chroma += nc;
      }
    } else {
      cv::resize(chroma, chroma, size, 0, 0, cv::INTER_LINEAR);
    }
  }
  lum = lum(cv::Rect(0, 0, width, height)).clone();
  chroma = chroma(cv::Rect(0, 0, width, height)).clone();
  cv::Scalar mean, stddev;
  cv::meanStdDev(lum, mean, stddev);
  lum = (lum - mean[0]) * (40.0 / std::max(stddev[0], 1e-6));
  cv::Mat lum3;
  cv::cvtColor(lum, lum3, cv::COLOR_GRAY2BGR);
  cv::Mat f = lum3 + chroma * 6.0 + cv::Scalar(120, 125, 130);
  cv::Mat img;
  f.convertTo(img, CV_8UC3);
  // Shapes and strokes: sharp edges and corners like a real room.
  const int n_shapes = std::max(20, width * height / 6000);
  for (int i = 0; i < n_shapes; ++i) {
    // Muted colours around a random grey: a room, not a cartoon.
    const int grey = rng.uniform(30, 226);
    // One draw per statement: the compiler picks the order of a call's arguments (GCC takes
    // them last to first on x86-64, first to last on arm64), and a seed's texture must be the
    // same everywhere. The order is x86-64's, so the textures rendered so far stay as they are.
    const int d2 = rng.uniform(-35, 36);
    const int d1 = rng.uniform(-35, 36);
    const int d0 = rng.uniform(-35, 36);
    const cv::Scalar col(std::clamp(grey + d0, 0, 255), std::clamp(grey + d1, 0, 255),
                         std::clamp(grey + d2, 0, 255));
    const int cy = rng.uniform(0, height);
    const cv::Point c(rng.uniform(0, width), cy);
    const int size = static_cast<int>(std::exp(rng.uniform(std::log(4.0), std::log(width / 16.0))));
    static const int kKind[10] = {0, 0, 0, 0, 1, 1, 1, 2, 2, 3};
    switch (kKind[rng.uniform(0, 10)]) {
      case 0:
        cv::rectangle(img, cv::Rect(c.x, c.y, size, std::max(2, size * rng.uniform(3, 12) / 8)),
                      col, cv::FILLED, cv::LINE_AA);
        break;
      case 1:
        cv::circle(img, c, std::max(2, size / 2), col, cv::FILLED, cv::LINE_AA);
        break;
      case 2: {
        const int dy = rng.uniform(-size, size);
        const cv::Point d(rng.uniform(-size, size), dy);
        cv::line(img, c, c + d * 2, col, std::max(1, size / 12), cv::LINE_AA);
        break;
      }
      default: {
        static const char* kWords[] = {"stereo", "depth", "face",  "0.4m",   "2.5m",
                                       "ROI",    "JPEG",  "calib", "webcam", "V4L2"};
        cv::putText(img, kWords[rng.uniform(0, 10)], c, cv::FONT_HERSHEY_SIMPLEX,
                    std::max(0.3, size / 40.0), col, std::max(1, size / 30), cv::LINE_AA);
      }
    }
  }
  if (contrast != 1.0) img.convertTo(img, CV_8UC3, contrast, 128.0 * (1.0 - contrast));
  return img;
}

std::vector<fs::path> BundledFacePhotos() {
  std::vector<fs::path> out;
  std::error_code ec;
  // Installed: <prefix>/share/stereodist/faces beside <prefix>/bin/<this program>; a build
  // tree falls back to the photos in the source tree.
  fs::path dir = fs::read_symlink("/proc/self/exe", ec).parent_path().parent_path() / "share" /
                 "stereodist" / "faces";
  if (ec || !fs::is_directory(dir, ec)) {
    dir = fs::path(STEREODIST_SOURCE_DIR) / "tests" / "data" / "faces";
  }
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    if (ext == ".jpg" || ext == ".jpeg" || ext == ".png") out.push_back(e.path());
  }
  std::sort(out.begin(), out.end(), [](const fs::path& a, const fs::path& b) {
    return NaturalLess(a.filename().string(), b.filename().string());
  });
  return out;
}

Result<FacePhoto> LoadFacePhoto(const fs::path& path, double face_width_m) {
  std::error_code ec;
  if (!fs::exists(path, ec))
    return MakeError(ErrorCode::kNotFound, path.string() + ": no such face photo");
  cv::Mat img;
  {
    // libpng prints "iCCP: known incorrect sRGB profile" for the bundled astronaut PNG
    // straight to fd 2; keep stderr to one line per real problem. Single-threaded here.
    std::fflush(stderr);
    const int saved = ::dup(2);
    const int devnull = ::open("/dev/null", O_WRONLY | O_CLOEXEC);
    if (saved >= 0 && devnull >= 0) ::dup2(devnull, 2);
    try {
      img = cv::imread(path.string(), cv::IMREAD_COLOR);
    } catch (const cv::Exception&) {
    }
    if (saved >= 0 && devnull >= 0) ::dup2(saved, 2);
    if (devnull >= 0) ::close(devnull);
    if (saved >= 0) ::close(saved);
  }
  if (img.empty()) {
    return MakeError(ErrorCode::kInvalidArgument, path.string() + ": cannot be read as an image");
  }
  if (img.cols < 64 || img.rows < 64) {
    return MakeError(ErrorCode::kInvalidArgument, path.string() + ": photo smaller than 64x64 px");
  }
  FacePhoto p;
  p.name = path.filename().string();
  cv::CascadeClassifier cascade;
  const std::string cascade_file =
      std::string(STEREODIST_CASCADE_DIR) + "/haarcascade_frontalface_default.xml";
  std::vector<cv::Rect> faces;
  std::vector<int> neighbours;
  if (cascade.load(cascade_file)) {
    cv::Mat grey;
    cv::cvtColor(img, grey, cv::COLOR_BGR2GRAY);
    cv::equalizeHist(grey, grey);
    const int min_side = std::min(img.cols, img.rows) / 6;
    cascade.detectMultiScale(grey, faces, neighbours, 1.05, 5, 0, cv::Size(min_side, min_side));
  }
  if (!faces.empty()) {
    // The detection with the most neighbours is the face; weaker ones are clutter (the
    // astronaut photo has a false positive on the suit).
    size_t best = 0;
    for (size_t i = 1; i < faces.size(); ++i) {
      if (neighbours[i] > neighbours[best]) best = i;
    }
    p.face_box_px = cv::Rect2d(faces[best]);
    p.detected = true;
  } else {
    const double s = 0.45 * std::min(img.cols, img.rows);
    p.face_box_px = cv::Rect2d((img.cols - s) / 2.0, (img.rows - s) / 2.0 - 0.05 * img.rows, s, s);
  }
  p.texel_m = face_width_m / p.face_box_px.width;
  p.texture = std::make_shared<MipTexture>(img, p.texel_m);
  return p;
}

cv::Mat MakeChessboardTexture(int cols, int rows, int px, double border_squares) {
  const int border_px = static_cast<int>(std::lround(border_squares * px));
  const int w = (cols + 1) * px + 2 * border_px, h = (rows + 1) * px + 2 * border_px;
  // Printed paper and toner, not pure 0/255.
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(232, 235, 236));
  for (int j = 0; j <= rows; ++j) {
    for (int i = 0; i <= cols; ++i) {
      if ((i + j) % 2 == 0) {
        img(cv::Rect(border_px + i * px, border_px + j * px, px, px)).setTo(cv::Scalar(24, 22, 22));
      }
    }
  }
  return img;
}

cv::Mat MakeCharucoTexture(int cols, int rows, int px, double border_squares,
                           double marker_fraction, int dictionary) {
  const int border_px = static_cast<int>(std::lround(border_squares * px));
  const int w = (cols + 1) * px + 2 * border_px, h = (rows + 1) * px + 2 * border_px;
  cv::Ptr<cv::aruco::CharucoBoard> board =
      cv::aruco::CharucoBoard::create(cols + 1, rows + 1, 1.0f, static_cast<float>(marker_fraction),
                                      cv::aruco::getPredefinedDictionary(dictionary));
  cv::Mat gray;
  board->draw(cv::Size(w, h), gray, border_px, 1);
  // Printed paper and toner, as the chessboard's.
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(232, 235, 236));
  img.setTo(cv::Scalar(24, 22, 22), gray < 128);
  return img;
}

cv::Mat MakeBlobTexture(int size, double sigma) {
  cv::Mat m(size, size, CV_32FC3);
  const double c = size / 2.0;  // centre in continuous coordinates (texel i centre at i+0.5)
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const double dx = x + 0.5 - c, dy = y + 0.5 - c;
      const float v =
          static_cast<float>(250.0 * std::exp(-(dx * dx + dy * dy) / (2 * sigma * sigma)));
      m.at<cv::Vec3f>(y, x) = cv::Vec3f(v, v, v);
    }
  }
  return m;
}

}  // namespace stereodist::synth
