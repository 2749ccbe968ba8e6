// rayslam-demo — synthetic dense tracking along a real camera trajectory, using the foundation only.
//
// For every pair of frames (i, i+stride) of the trajectory it synthesises a MASt3R-like pair prediction: a dense set
// of 3D points of frame j, expressed in frame i through the true relative pose T_ij with a per-pair scale factor
// (MASt3R's scale ambiguity), plus noise and outliers. It then recovers T_ij ∈ Sim(3) from identity by robust IRLS
// Gauss–Newton on the ray + distance residual of the central-ray camera (the uncalibrated MASt3R-SLAM residual),
// chains the estimates into a trajectory and reports its error. The full SLAM system replaces this loop later.
//
// rayslam-demo [--trajectory FILE] [--frames N] [--stride K] [--noise none|default|heavy] [--points M] [--seed S]
// Progress on stderr; the last line of stdout is one JSON object.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Cholesky>

#include "rayslam/camera/central_ray.hpp"
#include "rayslam/io/tum.hpp"
#include "rayslam/lie.hpp"
#include "rayslam/robust/loss.hpp"

using namespace rayslam;
using lie::SE3d;
using lie::Sim3d;

namespace {

struct Options {
  std::string trajectory = std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/trajectories/tum_rgbd/fr1_xyz_groundtruth.txt";
  int frames = 300;
  int stride = 5;
  int points = 3000;
  std::string noise = "default";
  unsigned seed = 1;
};

struct Noise {
  double ray_sigma = 0, depth_rel_sigma = 0, outlier_frac = 0, scale_jitter = 0;
};

Noise noise_preset(const std::string& name) {
  if (name == "none") return {};
  if (name == "default") return {0.002, 0.01, 0.05, 0.05};
  if (name == "heavy") return {0.006, 0.03, 0.25, 0.15};
  throw Error("--noise must be none, default or heavy, got '" + name + "'");
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      RAYSLAM_CHECK(i + 1 < argc, a << " needs a value");
      return argv[++i];
    };
    if (a == "--trajectory") o.trajectory = value();
    else if (a == "--frames") o.frames = std::stoi(value());
    else if (a == "--stride") o.stride = std::stoi(value());
    else if (a == "--points") o.points = std::stoi(value());
    else if (a == "--noise") o.noise = value();
    else if (a == "--seed") o.seed = static_cast<unsigned>(std::stoul(value()));
    else if (a == "--help" || a == "-h") {
      std::printf("rayslam-demo [--trajectory FILE] [--frames N] [--stride K] [--noise none|default|heavy] "
                  "[--points M] [--seed S]\n");
      std::exit(0);
    } else {
      throw Error("unknown argument '" + a + "' (try --help)");
    }
  }
  RAYSLAM_CHECK(o.frames >= 2 && o.stride >= 1 && o.points >= 10, "need --frames >= 2, --stride >= 1, --points >= 10");
  return o;
}

/// A synthetic trajectory (a slow loop) for machines without ../shared/data.
std::vector<io::StampedPose> synthetic_loop(int n) {
  std::vector<io::StampedPose> v;
  for (int i = 0; i < n; ++i) {
    const double a = 2.0 * M_PI * i / n;
    SE3d::Tangent x;
    x << std::cos(a), std::sin(a), 0.1 * std::sin(3 * a), 0.0, 0.0, a + M_PI / 2;
    v.push_back({i / 30.0, SE3d(lie::SO3d::exp(x.tail<3>()), x.head<3>())});
  }
  return v;
}

struct PairPrediction {
  std::vector<Eigen::Vector3d> X_i;  ///< prediction of pixel n in frame i
  std::vector<Eigen::Vector3d> X_j;  ///< prediction of pixel n in frame j (the frame to be tracked)
  std::vector<double> conf;          ///< per-pixel confidence (low for outliers, as MASt3R's Q often is not)
};

PairPrediction predict_pair(const Sim3d& T_ij, int m, const Noise& nz, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), depth(0.5, 4.0), unit(0.0, 1.0);
  std::normal_distribution<double> g(0.0, 1.0);
  PairPrediction p;
  for (int n = 0; n < m; ++n) {
    const double z = depth(rng);
    const Eigen::Vector3d Xj(u(rng) * 0.6 * z, u(rng) * 0.45 * z, z);  // inside a ~60° × 48° frustum
    Eigen::Vector3d Xi = T_ij.act(Xj);
    // Ray-direction noise and depth noise growing with distance.
    Xi += nz.ray_sigma * Xi.norm() * Eigen::Vector3d(g(rng), g(rng), g(rng));
    Xi *= 1.0 + nz.depth_rel_sigma * g(rng);
    if (unit(rng) < nz.outlier_frac) Xi = Eigen::Vector3d(u(rng), u(rng), 1.5 + u(rng)) * 2.0;
    p.X_i.push_back(Xi);
    p.X_j.push_back(Xj);
    p.conf.push_back(1.0 + 2.0 * unit(rng));
  }
  return p;
}

struct TrackResult {
  Sim3d T;
  int iterations = 0;
  double cost = 0;
  bool converged = false;
};

/// IRLS Gauss–Newton on r = [ψ(X_i) − ψ(P); ‖X_i‖ − ‖P‖], P = T·X_j, weights √C/σ, Huber per scalar row.
TrackResult track(const PairPrediction& p, const camera::CentralRayd& cam) {
  const double sigma_ray = 0.003, sigma_dist = 0.1;
  const robust::Huber<double> huber;
  TrackResult res;
  double prev_cost = -1;
  for (int it = 0; it < 50; ++it) {
    Eigen::Matrix<double, 7, 7> H = Eigen::Matrix<double, 7, 7>::Zero();
    Eigen::Matrix<double, 7, 1> b = Eigen::Matrix<double, 7, 1>::Zero();
    double cost = 0;
    for (size_t n = 0; n < p.X_j.size(); ++n) {
      Sim3d::ActJacobian J_P_T;
      const Eigen::Vector3d P = res.T.act(p.X_j[n], &J_P_T);
      if (!cam.valid_point(P) || !cam.valid_point(p.X_i[n])) continue;
      Eigen::Matrix3d J_psi;
      Eigen::Matrix<double, 1, 3> J_d;
      Eigen::Matrix<double, 4, 1> r;
      r.head<3>() = cam.project(p.X_i[n]) - cam.project(P, &J_psi);
      r[3] = cam.range(p.X_i[n]) - cam.range(P, &J_d);
      Eigen::Matrix<double, 4, 7> J;
      J.topRows<3>() = -J_psi * J_P_T;
      J.row(3) = -J_d * J_P_T;
      const double sq = std::sqrt(p.conf[n]);
      const Eigen::Vector4d s(sq / sigma_ray, sq / sigma_ray, sq / sigma_ray, sq / sigma_dist);
      for (int k = 0; k < 4; ++k) {
        const double w = s[k] * r[k];
        const double h = huber.weight(w * w);
        cost += 0.5 * huber(w * w).rho;
        const double ws = s[k] * s[k] * h;
        H += ws * J.row(k).transpose() * J.row(k);
        b -= ws * J.row(k).transpose() * r[k];
      }
    }
    const Eigen::LDLT<Eigen::Matrix<double, 7, 7>> ldlt(H);
    const Eigen::Matrix<double, 7, 1> dx = ldlt.solve(b);
    if (ldlt.info() != Eigen::Success || !dx.allFinite()) break;
    res.T = Sim3d::exp(dx) * res.T;  // left update
    res.iterations = it + 1;
    res.cost = cost;
    if (dx.norm() < 1e-8 || (prev_cost > 0 && std::abs(prev_cost - cost) < 1e-10 * prev_cost)) {
      res.converged = true;
      break;
    }
    prev_cost = cost;
  }
  return res;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const Options opt = parse(argc, argv);
    const Noise nz = noise_preset(opt.noise);
    std::vector<io::StampedPose> traj;
    std::string source = opt.trajectory;
    if (std::ifstream(opt.trajectory).good()) {
      traj = io::read_tum(opt.trajectory);
    } else {
      std::fprintf(stderr, "rayslam-demo: '%s' not found, using a synthetic loop trajectory\n", opt.trajectory.c_str());
      traj = synthetic_loop(opt.frames * opt.stride);
      source = "synthetic-loop";
    }
    std::vector<io::StampedPose> gt;
    for (size_t i = 0; i < traj.size() && int(gt.size()) < opt.frames; i += opt.stride) gt.push_back(traj[i]);
    RAYSLAM_CHECK(gt.size() >= 2, "trajectory has fewer than 2 frames at stride " << opt.stride);

    std::mt19937_64 rng(opt.seed);
    std::uniform_real_distribution<double> jitter(-1.0, 1.0);
    const camera::CentralRayd cam;
    std::vector<SE3d> est{gt[0].T_WC};
    double sum_rot = 0, sum_trans = 0, path = 0, max_rot = 0;
    int converged = 0, total_iters = 0;
    const auto t0 = std::chrono::steady_clock::now();
    for (size_t k = 1; k < gt.size(); ++k) {
      const SE3d T_ij = gt[k - 1].T_WC.inverse() * gt[k].T_WC;
      // MASt3R predicts frame j's points at an unknown scale s per pair: the Sim(3) to recover is (s·R, s·t).
      const double s = std::exp(nz.scale_jitter * jitter(rng));
      const Sim3d T_true(T_ij.so3(), T_ij.translation(), 1.0);
      PairPrediction pred = predict_pair(T_true, opt.points, nz, rng);
      for (auto& X : pred.X_j) X *= s;  // frame j's prediction is at scale s: the answer is T_ij·diag(1/s)
      const TrackResult tr = track(pred, cam);
      converged += tr.converged ? 1 : 0;
      total_iters += tr.iterations;
      // The scale is the pair's own; the rigid part is the relative pose.
      const SE3d T_hat(tr.T.so3(), tr.T.translation());
      const double rot_err = (T_hat.so3().inverse() * T_ij.so3()).log().norm() * 180.0 / M_PI;
      const double trans_err = (T_hat.translation() - T_ij.translation()).norm();
      sum_rot += rot_err;
      sum_trans += trans_err;
      max_rot = std::max(max_rot, rot_err);
      path += T_ij.translation().norm();
      est.push_back(est.back() * T_hat);
      if (k % 50 == 0) std::fprintf(stderr, "pair %zu/%zu: rot err %.4f deg, trans err %.5f m, %d iters\n", k,
                                    gt.size() - 1, rot_err, trans_err, tr.iterations);
    }
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    double ate2 = 0;
    for (size_t k = 0; k < gt.size(); ++k) ate2 += (est[k].translation() - gt[k].T_WC.translation()).squaredNorm();
    const double ate = std::sqrt(ate2 / gt.size());
    const size_t pairs = gt.size() - 1;
    const bool ok = converged == int(pairs);
    std::printf("{\"trajectory\": \"%s\", \"frames\": %zu, \"pairs\": %zu, \"noise\": \"%s\", \"points_per_pair\": %d, "
                "\"converged_pairs\": %d, \"mean_iterations\": %.2f, \"mean_rot_err_deg\": %.6f, \"max_rot_err_deg\": "
                "%.6f, \"mean_trans_err_m\": %.6f, \"path_length_m\": %.4f, \"ate_chained_m\": %.6f, "
                "\"ms_per_pair\": %.3f, \"status\": \"%s\"}\n",
                source.c_str(), gt.size(), pairs, opt.noise.c_str(), opt.points, converged,
                double(total_iters) / pairs, sum_rot / pairs, max_rot, sum_trans / pairs, path, ate,
                1e3 * secs / pairs, ok ? "ok" : "not_converged");
    return ok ? 0 : 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rayslam-demo: %s\n", e.what());
    return 1;
  }
}
