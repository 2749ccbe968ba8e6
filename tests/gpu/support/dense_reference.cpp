#include "dense_reference.hpp"

#include <Eigen/Cholesky>

namespace rayslam_test {

Eigen::VectorXd llt_solve(const Eigen::MatrixXd& A, const Eigen::VectorXd& b) { return A.llt().solve(b); }
Eigen::VectorXd ldlt_solve(const Eigen::MatrixXd& A, const Eigen::VectorXd& b) { return A.ldlt().solve(b); }

}  // namespace rayslam_test
