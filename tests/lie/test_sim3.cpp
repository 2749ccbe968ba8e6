// Property tests for Sim3 in double and float (see group_properties.hpp for the list).
#include "lie/group_properties.hpp"

// Explicit instantiation: every member of the group compiles, for both scalars and the views.
template class rayslam::lie::Sim3<double>;
template class rayslam::lie::Sim3<float>;
template class rayslam::lie::Map<rayslam::lie::Sim3<double>>;
template class rayslam::lie::Map<const rayslam::lie::Sim3<float>>;

TEST_CASE("Sim3<double> properties") { rayslam_test::run_group_properties<rayslam::lie::Sim3<double>>("Sim3<double>"); }
TEST_CASE("Sim3<float> properties") { rayslam_test::run_group_properties<rayslam::lie::Sim3<float>>("Sim3<float>"); }
