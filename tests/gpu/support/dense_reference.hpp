#pragma once
// Host references for the GPU tests' dense solves. Eigen's dense decompositions do not compile in an nvcc
// translation unit (host functions called from its host–device code), so they live in dense_reference.cpp, which
// the host compiler builds.
#include <Eigen/Core>

namespace rayslam_test {

/// x = A⁻¹·b through Eigen's LLT (A symmetric positive definite).
Eigen::VectorXd llt_solve(const Eigen::MatrixXd& A, const Eigen::VectorXd& b);
/// x = A⁻¹·b through Eigen's LDLᵀ with pivoting (A symmetric).
Eigen::VectorXd ldlt_solve(const Eigen::MatrixXd& A, const Eigen::VectorXd& b);

}  // namespace rayslam_test
