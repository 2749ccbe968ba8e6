// rayslam-demo --policy par, the default (its own translation unit: demo_run.hpp).
#include "demo_run_impl.hpp"

namespace rayslam_demo {
Summary run_par(const RunInputs& in) { return run_model(in, in.net, exec::Par(in.pool)); }
}  // namespace rayslam_demo
