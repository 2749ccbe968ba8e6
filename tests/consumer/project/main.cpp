// A downstream project: uses the groups, a camera and a loss, and (when the package was built with it) CHOLMOD.
#include <rayslam/rayslam.hpp>

#include <cstdio>
#ifdef RAYSLAM_HAS_CHOLMOD
#include <cholmod.h>
#endif

int main() {
  using namespace rayslam;
  const lie::Sim3d T = lie::Sim3d::exp((lie::Sim3d::Tangent() << 0.1, 0.2, 0.3, 0.01, 0.02, 0.03, 0.1).finished());
  const double err = (T.inverse() * T).log().norm();
  const auto cam = camera::Pinholed::make(500, 500, 256, 192, 512, 384);
  const auto uv = cam.project(T.act(Eigen::Vector3d(0, 0, 2)));
  const double w = robust::Huber<double>{}.weight(4.0);
  int cholmod_ok = 1;
#ifdef RAYSLAM_HAS_CHOLMOD
  cholmod_common c;
  cholmod_ok = cholmod_start(&c);
  cholmod_finish(&c);
#endif
  std::printf("consumer: err=%.3g uv=(%.2f, %.2f) w=%.4f cholmod=%d\n", err, uv.x(), uv.y(), w, cholmod_ok);
  return (err < 1e-12 && cholmod_ok == 1) ? 0 : 1;
}
