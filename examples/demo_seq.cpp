// rayslam-demo --policy seq (its own translation unit: demo_run.hpp).
#include "demo_run_impl.hpp"

namespace rayslam_demo {
Summary run_seq(const RunInputs& in) { return run_model(in, in.net, exec::seq); }
}  // namespace rayslam_demo
