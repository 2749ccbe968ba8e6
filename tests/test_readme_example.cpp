// The README's usage example, compiled and checked so that it stays true.
#include <doctest/doctest.h>

#include <rayslam/rayslam.hpp>

TEST_CASE("README usage example") {
  using namespace rayslam;
  // ---- begin README snippet ----
  float poses[8] = {0, 0, 0, 0, 0, 0, 1, 1};
  lie::Map<lie::Sim3f> T(poses);

  lie::Sim3f::Tangent delta;
  delta << 0.01f, 0, 0, 0, 0.02f, 0, 0.001f;
  T = lie::Sim3f::exp(delta) * T;

  const Eigen::Vector3f X(0.1f, -0.2f, 2.0f);
  lie::Sim3f::ActJacobian J_P_T;
  const Eigen::Vector3f P = T.act(X, &J_P_T);

  camera::CentralRay<float> ray_cam;
  camera::CentralRay<float>::ProjectJacobian J_psi_P;
  const Eigen::Vector3f psi = ray_cam.project(P, &J_psi_P);
  const Eigen::Matrix<float, 3, 7> J = J_psi_P * J_P_T;

  const robust::Huber<float> huber;
  const float w = huber.weight(psi.squaredNorm());
  // ---- end README snippet ----
  CHECK(poses[7] == doctest::Approx(std::exp(0.001f)));  // the view wrote the caller's buffer
  CHECK(poses[0] == doctest::Approx(0.01f).epsilon(1e-3));
  CHECK(psi.norm() == doctest::Approx(1.0f));
  CHECK((J_P_T.leftCols<3>() - Eigen::Matrix3f::Identity()).norm() == 0.0f);
  CHECK(J.allFinite());
  CHECK(w == 1.0f);
}

#include <rayslam/slam.hpp>
#include <rayslam/synth/network.hpp>

namespace {
/// The README's MyNetwork, here backed by the synthetic predictor.
struct MyNetwork {
  rayslam::synth::Network* net;
  rayslam::slam::ImagePrediction mono(int frame) { return net->mono(frame); }
  rayslam::slam::PairPrediction pair(int i, int j) { return net->pair(i, j); }
};
}  // namespace

TEST_CASE("README system example") {
  using namespace rayslam;
  std::vector<lie::SE3d> T;
  std::vector<Eigen::Vector3d> c;
  std::vector<double> timestamp;
  for (int i = 0; i < 6; ++i) {
    T.emplace_back(lie::SO3d::exp(Eigen::Vector3d(0, 0.02 * i, 0)), Eigen::Vector3d(0.02 * i, 0, 0));
    c.push_back(T.back().translation());
    timestamp.push_back(0.1 * i);
  }
  const synth::Predictor P(synth::Scene::around(c, 1), synth::ImagingModel::pinhole(64, 48, 50), synth::NoiseModel::none());
  synth::Network synthetic(P, T);
  const int n = 6;
  // ---- begin README snippet (system) ----
  MyNetwork net{&synthetic};
  slam::SystemConfig cfg;
  cfg.width = 64;   // (not in the README: the synthetic images here are small)
  cfg.height = 48;
  exec::ThreadPool pool(4);
  slam::System<MyNetwork, residual::RayDistance<double>, exec::Par> sys(net, cfg, {}, exec::Par(pool));
  for (int f = 0; f < n; ++f) sys.process(f, timestamp[f]);
  const auto poses = sys.frame_poses();
  const auto map = sys.dense_map();
  // ---- end README snippet (system) ----
  CHECK(poses.size() == 6);
  CHECK(map.size() > 0);
}
