// Full-search benchmark: runs FaceDetector::FullSearch (the complete search for new faces)
// on images with the coarse pyramid levels on a shrunk image (detect.search_downscale, the
// default) and without (the search before it was shrunk), and prints, per image and in total,
// the faces each found, how many of those found without are found with (box IoU >= 0.5), their
// IoU, and the thread CPU time of one search. Images: files, every n-th left frame of
// recorded sessions, and the bundled face photos pasted into clutter at several sizes and
// places. Prints numbers; asserts nothing.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>
#include <string>
#include <vector>

#include "bench_util.h"
#include "stereodist/base/files.h"
#include "stereodist/detect/face_detector.h"

namespace sd = stereodist;
namespace fs = std::filesystem;

namespace {

using sd::bench::ThreadCpuMs;

double Iou(const cv::Rect2d& a, const cv::Rect2d& b) {
  const double i = (a & b).area();
  const double u = a.area() + b.area() - i;
  return u > 0 ? i / u : 0.0;
}

struct Image {
  std::string name;
  cv::Mat gray;
};

// The photo's face, found by a slow careful search (as the detector tests do).
cv::Rect ReferenceFace(const cv::Mat& photo) {
  cv::CascadeClassifier c(std::string(STEREODIST_CASCADE_DIR) +
                          "/haarcascade_frontalface_default.xml");
  std::vector<cv::Rect> faces;
  std::vector<int> neighbours;
  if (!c.empty()) c.detectMultiScale(photo, faces, neighbours, 1.05, 5, 0, cv::Size(40, 40));
  cv::Rect best;
  int most = -1;
  for (size_t i = 0; i < faces.size(); ++i) {
    if (neighbours[i] > most) {
      most = neighbours[i];
      best = faces[i];
    }
  }
  return best;
}

// `photo` pasted into smooth grey clutter of `size` so its face is `face_px` wide at (x, y).
cv::Mat Scene(const cv::Mat& photo, const cv::Rect& ref, cv::Size size, int face_px, int x, int y,
              uint64_t seed) {
  cv::Mat scene(size, CV_8U);
  cv::RNG rng(seed);
  rng.fill(scene, cv::RNG::UNIFORM, 60, 200);
  cv::GaussianBlur(scene, scene, cv::Size(0, 0), 3.0);
  const double scale = 1.0 * face_px / ref.width;
  cv::Mat small;
  cv::resize(photo, small, cv::Size(), scale, scale, scale < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
  const int ox = x - static_cast<int>(std::lround(ref.x * scale));
  const int oy = y - static_cast<int>(std::lround(ref.y * scale));
  const cv::Rect dst = cv::Rect(ox, oy, small.cols, small.rows) & cv::Rect(cv::Point(), size);
  small(cv::Rect(dst.x - ox, dst.y - oy, dst.width, dst.height)).copyTo(scene(dst));
  return scene;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"FullSearch with and without the shrunk coarse levels: faces, IoU, CPU"};
  std::vector<std::string> files, sessions;
  int every = 10, repeat = 3;
  bool scenes = false, quiet = false;
  std::string only;
  int min_face_px = 32, max_face_px = 320;
  app.add_option("--image", files, "image files (grey)");
  app.add_option("--session", sessions, "recorded session directories: their left frames");
  app.add_option("--every", every, "every n-th left frame of a session");
  app.add_flag("--scenes", scenes, "the bundled face photos in clutter, sizes 40..300 px");
  app.add_option("--repeat", repeat, "searches timed per image (median)");
  app.add_option("--only", only, "old|new: run only that search, once per image (callgrind)");
  app.add_flag("--quiet", quiet, "totals only");
  app.add_option("--min-face-px", min_face_px, "detect.min_face_px (the pipeline derives it)");
  app.add_option("--max-face-px", max_face_px, "detect.max_face_px (at most the image height)");
  CLI11_PARSE(app, argc, argv);

  std::vector<Image> images;
  for (const std::string& f : files) images.push_back({f, cv::imread(f, cv::IMREAD_GRAYSCALE)});
  for (const std::string& s : sessions) {
    std::vector<fs::path> left;
    for (const auto& e : fs::directory_iterator(s)) {
      if (e.path().filename().string().rfind("left_", 0) == 0) left.push_back(e.path());
    }
    std::sort(left.begin(), left.end());
    for (size_t i = 0; i < left.size(); i += static_cast<size_t>(std::max(1, every))) {
      images.push_back({left[i].string(), cv::imread(left[i].string(), cv::IMREAD_GRAYSCALE)});
    }
  }
  if (scenes) {
    const std::string dir = std::string(STEREODIST_TEST_DATA_DIR) + "/faces/";
    int seed = 1;
    for (const char* p :
         {"grace_hopper.jpg", "obama_2012_official_400x500.jpg", "astronaut_eileen_collins.png"}) {
      const cv::Mat photo = cv::imread(dir + p, cv::IMREAD_GRAYSCALE);
      const cv::Rect ref = ReferenceFace(photo);
      if (ref.width <= 0) continue;
      for (cv::Size size : {cv::Size(640, 480), cv::Size(1280, 720)}) {
        for (int face_px : {40, 50, 64, 80, 100, 130, 170, 220, 280}) {
          if (face_px * 1.6 > size.height) continue;
          for (int pos = 0; pos < 3; ++pos) {
            const int x = (size.width - face_px) * (1 + 2 * pos) / 7 + 3 * pos;
            const int y = (size.height - face_px) * (2 + pos) / 6 + pos;
            images.push_back({std::string(p) + " " + std::to_string(size.width) + "x" +
                                  std::to_string(size.height) + " face " + std::to_string(face_px) +
                                  " px at " + std::to_string(x) + "," + std::to_string(y),
                              Scene(photo, ref, size, face_px, x, y, ++seed)});
          }
        }
      }
    }
  }

  int old_faces = 0, new_faces = 0, kept = 0, added = 0;
  double iou_sum = 0.0;
  std::vector<double> old_ms, new_ms;
  for (const Image& im : images) {
    if (im.gray.empty()) {
      std::fprintf(stderr, "%s: cannot be read\n", im.name.c_str());
      return 1;
    }
    sd::FaceDetectorOptions o_old, o_new;
    o_old.min_face_px = o_new.min_face_px = min_face_px;
    o_old.max_face_px = o_new.max_face_px =
        std::max(min_face_px, std::min({max_face_px, im.gray.cols, im.gray.rows}));
    o_old.search_downscale = false;
    auto d_old = sd::FaceDetector::Create(o_old, im.gray.size());
    auto d_new = sd::FaceDetector::Create(o_new, im.gray.size());
    if (!d_old || !d_new) {
      std::fprintf(stderr, "%s\n", (d_old ? d_new : d_old).error().message.c_str());
      return 1;
    }
    if (only == "old" || only == "new") {
      const auto f = (only == "old" ? *d_old : *d_new)->FullSearch(im.gray);
      std::printf("%s: %zu faces\n", im.name.c_str(), f.size());
      continue;
    }
    std::vector<cv::Rect2d> a, b;
    std::vector<double> ta, tb;
    for (int r = 0; r < std::max(1, repeat); ++r) {
      double t0 = ThreadCpuMs();
      a = (*d_old)->FullSearch(im.gray);
      double t1 = ThreadCpuMs();
      b = (*d_new)->FullSearch(im.gray);
      double t2 = ThreadCpuMs();
      ta.push_back(t1 - t0);
      tb.push_back(t2 - t1);
    }
    std::sort(ta.begin(), ta.end());
    std::sort(tb.begin(), tb.end());
    old_ms.push_back(ta[ta.size() / 2]);
    new_ms.push_back(tb[tb.size() / 2]);
    old_faces += static_cast<int>(a.size());
    new_faces += static_cast<int>(b.size());
    std::string line;
    for (const cv::Rect2d& f : a) {
      double best = 0.0;
      for (const cv::Rect2d& g : b) best = std::max(best, Iou(f, g));
      kept += best >= 0.5;
      iou_sum += best;
      char buf[128];
      std::snprintf(buf, sizeof buf, " [%.0f,%.0f %.0fx%.0f iou %.2f]", f.x, f.y, f.width, f.height,
                    best);
      line += buf;
    }
    for (const cv::Rect2d& g : b) {
      double best = 0.0;
      for (const cv::Rect2d& f : a) best = std::max(best, Iou(f, g));
      if (best < 0.5) {
        ++added;
        char buf[128];
        std::snprintf(buf, sizeof buf, " +new[%.0f,%.0f %.0fx%.0f]", g.x, g.y, g.width, g.height);
        line += buf;
      }
    }
    if (!quiet) {
      std::printf("%s: old %zu new %zu (%.2f / %.2f ms)%s\n", im.name.c_str(), a.size(), b.size(),
                  ta[ta.size() / 2], tb[tb.size() / 2], line.c_str());
    }
  }
  if (only.empty()) {
    double so = 0, sn = 0;
    for (double x : old_ms) so += x;
    for (double x : new_ms) sn += x;
    std::printf(
        "images %zu: faces old %d new %d; old found by new (IoU >= 0.5) %d, mean IoU %.3f; new "
        "only %d; mean CPU per search old %.2f ms new %.2f ms\n",
        images.size(), old_faces, new_faces, kept, old_faces ? iou_sum / old_faces : 0.0, added,
        images.empty() ? 0.0 : so / images.size(), images.empty() ? 0.0 : sn / images.size());
  }
  return 0;
}
