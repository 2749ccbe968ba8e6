// Property tests for SE3 in double and float (see group_properties.hpp for the list).
#include "lie/group_properties.hpp"

// Explicit instantiation: every member of the group compiles, for both scalars and the views.
template class rayslam::lie::SE3<double>;
template class rayslam::lie::SE3<float>;
template class rayslam::lie::Map<rayslam::lie::SE3<double>>;
template class rayslam::lie::Map<const rayslam::lie::SE3<float>>;

TEST_CASE("SE3<double> properties") { rayslam_test::run_group_properties<rayslam::lie::SE3<double>>("SE3<double>"); }
TEST_CASE("SE3<float> properties") { rayslam_test::run_group_properties<rayslam::lie::SE3<float>>("SE3<float>"); }
