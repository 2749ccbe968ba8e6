// Property tests for SO3 in double and float (see group_properties.hpp for the list).
#include "lie/group_properties.hpp"

// Explicit instantiation: every member of the group compiles, for both scalars and the views.
template class rayslam::lie::SO3<double>;
template class rayslam::lie::SO3<float>;
template class rayslam::lie::Map<rayslam::lie::SO3<double>>;
template class rayslam::lie::Map<const rayslam::lie::SO3<float>>;

TEST_CASE("SO3<double> properties") { rayslam_test::run_group_properties<rayslam::lie::SO3<double>>("SO3<double>"); }
TEST_CASE("SO3<float> properties") { rayslam_test::run_group_properties<rayslam::lie::SO3<float>>("SO3<float>"); }
