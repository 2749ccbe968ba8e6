// Multi-view geometry side by side with OpenCV on the same inputs in the same run, one thread: a synthetic room seen
// by a 640×480 pinhole (f = 525, TUM's) along the real TUM fr1_xyz trajectory, landmarks on the room's surfaces,
// 0.7 px noise and 0 / 30 / 60 % outliers (uniform pixels).
//  * PnP + RANSAC against solvePnPRansac (P3P, SQPnP and EPnP minimal solvers): every frame once per iteration;
//    success = rotation within 1° and camera centre within 5 cm;
//  * the essential matrix + RANSAC against findEssentialMat + recoverPose: 25 pairs of frames ≥ 0.15 m apart, the
//    outliers in the pair; both capped at 10 000 samples; success = rotation within 1° and translation direction
//    within 5°.
// Counters: the success rate and the median errors of the successes.
//   build/bin/bench_geometry --benchmark_min_time=1
// pycolmap, the Python peer, runs on the same inputs: build/bin/bench_geometry --dump DIR, then
// python bench/pycolmap_geometry.py DIR (bench/RESULTS.md has both). RAYSLAM_BENCH_CONFIDENCE overrides our essential
// RANSAC's confidence (COLMAP draws 3x the adaptive count: 0.999999999 matches its 0.999).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "rayslam/camera/pinhole.hpp"
#include "rayslam/geometry/absolute_pose.hpp"
#include "rayslam/geometry/two_view.hpp"
#include "rayslam/io/atomic_file.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/synth/landmarks.hpp"

using namespace rayslam;

namespace {

struct Frame {
  lie::SE3d T_CW;
  std::vector<Eigen::Vector3d> X;
  std::vector<Eigen::Vector2d> uv;
  std::vector<int> landmark;
};

const camera::Pinhole<double> kCam = camera::Pinhole<double>::make(525, 525, 319.5, 239.5, 640, 480);

std::vector<Frame> make_frames(double outliers) {
  std::vector<lie::SE3d> T_WB;
  const std::string path = std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/trajectories/tum_rgbd/fr1_xyz_groundtruth.txt";
  try {
    const auto traj = io::read_trajectory(path, io::TrajectoryReadOptions{});
    for (std::size_t i = 0; i < traj.size() && T_WB.size() < 60; i += 10) T_WB.push_back(traj[i].T_WC);
  } catch (const Error&) {  // no shared data: a circle of poses looking inwards
    for (int i = 0; i < 60; ++i) {
      const double a = 0.05 * i;
      T_WB.push_back(lie::SE3d(lie::SO3d::exp(Eigen::Vector3d(0, a, 0)), Eigen::Vector3d(0.3 * std::sin(a), 0, 0)));
    }
  }
  std::vector<Eigen::Vector3d> centres;
  for (const auto& T : T_WB) centres.push_back(T.translation());
  const synth::Scene scene = synth::Scene::around(centres, 7);
  const std::vector<synth::RigCamera<camera::Pinhole<double>>> rig{{kCam, lie::SE3d()}};
  const synth::Landmarks lm = synth::sample_landmarks(scene, T_WB, rig, 3000, 11);
  synth::ObservationParams op;
  op.noise_px = 0.7;
  op.outlier_fraction = outliers;
  op.seed = 13;
  const auto obs = synth::observe(scene, lm, T_WB, rig, op);
  std::vector<Frame> frames(T_WB.size());
  for (std::size_t f = 0; f < T_WB.size(); ++f) frames[f].T_CW = T_WB[f].inverse();
  for (const auto& o : obs) {
    frames[std::size_t(o.frame)].X.push_back(lm.points[std::size_t(o.landmark)]);
    frames[std::size_t(o.frame)].uv.push_back(o.uv);
    frames[std::size_t(o.frame)].landmark.push_back(o.landmark);
  }
  return frames;
}

const std::vector<Frame>& frames(int outlier_percent) {
  static const std::vector<Frame> f0 = make_frames(0.0), f30 = make_frames(0.3), f60 = make_frames(0.6);
  return outlier_percent == 0 ? f0 : outlier_percent == 30 ? f30 : f60;
}

constexpr double kThreshold = 2.0;  // px
constexpr double kConfidence = 0.999;

struct Accuracy {
  std::vector<double> rot_deg, trans_m;
  int success = 0, total = 0;
  double points = 0;  ///< observations per frame
  double refine_iterations = 0, ransac_iterations = 0;
  void add(const lie::SE3d& T, const lie::SE3d& truth, bool ok) {
    ++total;
    if (!ok) return;
    const double r = (T.so3().inverse() * truth.so3()).log().norm() * 180 / M_PI;
    // Camera centres: the translation error a user sees.
    const double t = (T.inverse().translation() - truth.inverse().translation()).norm();
    if (r < 1 && t < 0.05) ++success, rot_deg.push_back(r), trans_m.push_back(t);
  }
  static double median(std::vector<double> v) {
    if (v.empty()) return std::nan("");
    std::nth_element(v.begin(), v.begin() + long(v.size() / 2), v.end());
    return v[v.size() / 2];
  }
  void report(benchmark::State& st) const {
    st.counters["success"] = total ? double(success) / total : 0;
    st.counters["rot_deg_med"] = median(rot_deg);
    st.counters["trans_mm_med"] = 1000 * median(trans_m);
    st.counters["frames"] = total;
    st.counters["points"] = points;
    if (refine_iterations > 0) st.counters["refine_it"] = refine_iterations / total;
    if (ransac_iterations > 0) st.counters["samples"] = ransac_iterations / total;
  }
};

void BM_rayslam(benchmark::State& st) {
  const auto& fr = frames(int(st.range(0)));
  geometry::AbsolutePoseParams prm;
  prm.ransac.threshold = kThreshold;
  prm.ransac.confidence = kConfidence;
  Accuracy acc;
  for (auto _ : st) {
    acc = Accuracy();
    for (const Frame& f : fr) {
      const geometry::AbsolutePose r = geometry::estimate_pose(kCam, f.uv, f.X, prm);
      benchmark::DoNotOptimize(r.T_CW);
      acc.refine_iterations += r.refinement_iterations;
      acc.ransac_iterations += r.iterations;
      acc.add(r.T_CW, f.T_CW, r.status == Status::ok);
    }
  }
  for (const Frame& f : fr) acc.points += double(f.X.size()) / double(fr.size());
  acc.report(st);
  st.SetItemsProcessed(int64_t(st.iterations()) * int64_t(fr.size()));
}

void BM_opencv(benchmark::State& st, int flag) {
  cv::setNumThreads(1);
  const auto& fr = frames(int(st.range(0)));
  std::vector<std::vector<cv::Point3d>> X(fr.size());
  std::vector<std::vector<cv::Point2d>> uv(fr.size());
  for (std::size_t k = 0; k < fr.size(); ++k)
    for (std::size_t i = 0; i < fr[k].X.size(); ++i) {
      X[k].emplace_back(fr[k].X[i].x(), fr[k].X[i].y(), fr[k].X[i].z());
      uv[k].emplace_back(fr[k].uv[i].x(), fr[k].uv[i].y());
    }
  const cv::Matx33d K(kCam.fx, 0, kCam.cx, 0, kCam.fy, kCam.cy, 0, 0, 1);
  Accuracy acc;
  for (auto _ : st) {
    acc = Accuracy();
    for (std::size_t k = 0; k < fr.size(); ++k) {
      cv::Mat rvec, tvec;
      const bool ok = cv::solvePnPRansac(X[k], uv[k], K, cv::noArray(), rvec, tvec, false, 10000, float(kThreshold),
                                         kConfidence, cv::noArray(), flag);
      lie::SE3d T;
      if (ok) {
        const Eigen::Vector3d w(rvec.at<double>(0), rvec.at<double>(1), rvec.at<double>(2));
        T = lie::SE3d(lie::SO3d::exp(w), Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)));
      }
      acc.add(T, fr[k].T_CW, ok);
    }
  }
  for (const Frame& f : fr) acc.points += double(f.X.size()) / double(fr.size());
  acc.report(st);
  st.SetItemsProcessed(int64_t(st.iterations()) * int64_t(fr.size()));
}

/// Correspondences between two frames whose centres lie 0.15 m apart or more (fr1_xyz sways by about ±0.2 m): the
/// landmarks both observe, from the outlier-free frames, then the asked share of the second view's pixels replaced
/// by uniform ones (so the pair, not each view, has that share of outliers).
struct Pair {
  lie::SE3d T_21;
  std::vector<Eigen::Vector2d> uv1, uv2;
  std::vector<Eigen::Vector3d> f1, f2;
};

std::vector<Pair> make_pairs(int outlier_percent) {
  const auto& fr = frames(0);
  std::vector<Pair> pairs;
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(0, 1);
  for (std::size_t a = 0; a < fr.size() && pairs.size() < 25; a += 2) {
    std::size_t b = a + 1;
    while (b < fr.size() && (fr[b].T_CW.inverse().translation() - fr[a].T_CW.inverse().translation()).norm() < 0.15) ++b;
    if (b >= fr.size()) continue;
    const Frame &A = fr[a], &B = fr[b];
    Pair p;
    p.T_21 = B.T_CW * A.T_CW.inverse();
    std::vector<int> where(4000, -1);
    for (std::size_t i = 0; i < B.landmark.size(); ++i) where[std::size_t(B.landmark[i])] = int(i);
    for (std::size_t i = 0; i < A.landmark.size(); ++i) {
      const int j = where[std::size_t(A.landmark[i])];
      if (j >= 0) p.uv1.push_back(A.uv[i]), p.uv2.push_back(B.uv[std::size_t(j)]);
    }
    std::vector<std::size_t> order(p.uv2.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::shuffle(order.begin(), order.end(), rng);
    for (std::size_t k = 0; k < order.size() * std::size_t(outlier_percent) / 100; ++k)
      p.uv2[order[k]] = Eigen::Vector2d(u(rng) * 639, u(rng) * 479);
    for (std::size_t i = 0; i < p.uv1.size(); ++i)
      p.f1.push_back(kCam.unproject(p.uv1[i])), p.f2.push_back(kCam.unproject(p.uv2[i]));
    pairs.push_back(std::move(p));
  }
  return pairs;
}

const std::vector<Pair>& pairs(int outlier_percent) {
  static const std::vector<Pair> p0 = make_pairs(0), p30 = make_pairs(30), p60 = make_pairs(60);
  return outlier_percent == 0 ? p0 : outlier_percent == 30 ? p30 : p60;
}

struct TwoViewAccuracy {
  std::vector<double> rot_deg, dir_deg;
  int success = 0, total = 0;
  double points = 0, refine_iterations = 0, refine_failed = 0;
  void add(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const lie::SE3d& truth, bool ok) {
    ++total;
    if (!ok) return;
    const double r = Eigen::AngleAxisd(R.transpose() * truth.rotation_matrix()).angle() * 180 / M_PI;
    const double d = std::acos(std::clamp(t.normalized().dot(truth.translation().normalized()), -1.0, 1.0)) * 180 / M_PI;
    if (r < 1 && d < 5) ++success, rot_deg.push_back(r), dir_deg.push_back(d);
  }
  void report(benchmark::State& st) const {
    st.counters["success"] = total ? double(success) / total : 0;
    st.counters["rot_deg_med"] = Accuracy::median(rot_deg);
    st.counters["dir_deg_med"] = Accuracy::median(dir_deg);
    st.counters["pairs"] = total;
    if (refine_iterations > 0) st.counters["refine_it"] = refine_iterations / total;
    if (refine_iterations > 0) st.counters["refine_not_ok"] = refine_failed / total;
    st.counters["points"] = points;
  }
};

void BM_rayslam_essential(benchmark::State& st) {
  const auto& ps = pairs(int(st.range(0)));
  geometry::RelativePoseParams prm;
  prm.ransac.threshold = kThreshold / kCam.fx;
  prm.ransac.confidence = kConfidence;
  prm.refine = st.range(1) != 0;
  if (std::getenv("RAYSLAM_BENCH_CONFIDENCE")) prm.ransac.confidence = std::atof(std::getenv("RAYSLAM_BENCH_CONFIDENCE"));
  TwoViewAccuracy acc;
  for (auto _ : st) {
    acc = TwoViewAccuracy();
    for (const Pair& p : ps) {
      const geometry::RelativePose r = geometry::estimate_relative_pose(p.f1, p.f2, prm);
      benchmark::DoNotOptimize(r.E);
      acc.refine_iterations += r.refinement_iterations;
      acc.refine_failed += r.refinement != Status::ok;
      acc.add(r.T_21.rotation_matrix(), r.T_21.translation(), p.T_21, r.status == Status::ok);
    }
  }
  for (const Pair& p : ps) acc.points += double(p.f1.size()) / double(ps.size());
  acc.report(st);
  st.SetItemsProcessed(int64_t(st.iterations()) * int64_t(ps.size()));
}

void BM_opencv_essential(benchmark::State& st) {
  cv::setNumThreads(1);
  const auto& ps = pairs(int(st.range(0)));
  std::vector<std::vector<cv::Point2d>> a(ps.size()), b(ps.size());
  for (std::size_t k = 0; k < ps.size(); ++k)
    for (std::size_t i = 0; i < ps[k].uv1.size(); ++i)
      a[k].emplace_back(ps[k].uv1[i].x(), ps[k].uv1[i].y()), b[k].emplace_back(ps[k].uv2[i].x(), ps[k].uv2[i].y());
  const cv::Matx33d K(kCam.fx, 0, kCam.cx, 0, kCam.fy, kCam.cy, 0, 0, 1);
  TwoViewAccuracy acc;
  for (auto _ : st) {
    acc = TwoViewAccuracy();
    for (std::size_t k = 0; k < ps.size(); ++k) {
      cv::Mat mask;
      const cv::Mat E = cv::findEssentialMat(a[k], b[k], K, cv::RANSAC, kConfidence, kThreshold, 10000, mask);
      Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
      Eigen::Vector3d t = Eigen::Vector3d::Zero();
      bool ok = E.rows == 3 && E.cols == 3;
      if (ok) {
        cv::Mat Rc, tc;
        ok = cv::recoverPose(E, a[k], b[k], K, Rc, tc, mask) > 0;
        for (int i = 0; i < 3; ++i) {
          t[i] = tc.at<double>(i);
          for (int j = 0; j < 3; ++j) R(i, j) = Rc.at<double>(i, j);
        }
      }
      acc.add(R, t, ps[k].T_21, ok);
    }
  }
  for (const Pair& p : ps) acc.points += double(p.f1.size()) / double(ps.size());
  acc.report(st);
  st.SetItemsProcessed(int64_t(st.iterations()) * int64_t(ps.size()));
}

}  // namespace

// Second argument: the relative-pose refinement on (1) or off (0).
BENCHMARK(BM_rayslam_essential)->ArgsProduct({{0, 30, 60}, {0, 1}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_opencv_essential)->Arg(0)->Arg(30)->Arg(60)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_rayslam)->Arg(0)->Arg(30)->Arg(60)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_opencv, p3p, cv::SOLVEPNP_P3P)->Arg(0)->Arg(30)->Arg(60)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_opencv, sqpnp, cv::SOLVEPNP_SQPNP)->Arg(0)->Arg(30)->Arg(60)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_opencv, epnp, cv::SOLVEPNP_EPNP)->Arg(0)->Arg(30)->Arg(60)->Unit(benchmark::kMillisecond);
namespace {

/// Writes the benchmark's inputs for bench/pycolmap_geometry.py (the Python peer): DIR/pnp_P.txt and DIR/pairs_P.txt
/// for P = 0, 30, 60 % outliers, each atomically (io/atomic_file.hpp). Lines: "frame n  qw qx qy qz tx ty tz" (the
/// true T_CW) then n × "u v X Y Z"; "pair n  qw qx qy qz tx ty tz" (the true T_21) then n × "u1 v1 u2 v2".
void dump_inputs(const std::string& dir) {
  auto pose = [](std::ostream& os, const lie::SE3d& T) {
    const Eigen::Quaterniond q(T.so3().quaternion());
    os << q.w() << ' ' << q.x() << ' ' << q.y() << ' ' << q.z() << ' ' << T.translation().transpose() << '\n';
  };
  auto header = [](std::ostream& os) {
    os.precision(17);
    os << "camera " << kCam.fx << ' ' << kCam.fy << ' ' << kCam.cx << ' ' << kCam.cy << " 640 480 threshold "
       << kThreshold << " confidence " << kConfidence << '\n';
  };
  for (int p : {0, 30, 60}) {
    io::write_file_atomically(dir + "/pnp_" + std::to_string(p) + ".txt", [&](std::ostream& os) {
      header(os);
      for (const Frame& f : frames(p)) {
        os << "frame " << f.X.size() << ' ';
        pose(os, f.T_CW);
        for (std::size_t i = 0; i < f.X.size(); ++i) os << f.uv[i].transpose() << ' ' << f.X[i].transpose() << '\n';
      }
    });
    io::write_file_atomically(dir + "/pairs_" + std::to_string(p) + ".txt", [&](std::ostream& os) {
      header(os);
      for (const Pair& q : pairs(p)) {
        os << "pair " << q.uv1.size() << ' ';
        pose(os, q.T_21);
        for (std::size_t i = 0; i < q.uv1.size(); ++i) os << q.uv1[i].transpose() << ' ' << q.uv2[i].transpose() << '\n';
      }
    });
  }
}

}  // namespace

// `bench_geometry --dump DIR` writes the inputs for the Python peer and exits; otherwise Google Benchmark's main.
int main(int argc, char** argv) {
  if (argc == 3 && std::string(argv[1]) == "--dump") {
    try {
      dump_inputs(argv[2]);
      return 0;
    } catch (const Error& e) {
      std::fprintf(stderr, "bench_geometry: %s\n", e.what());
      return 1;
    }
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
