#pragma once
/// \file two_view_init.hpp
/// Monocular map initialisation with model selection, as in ORB-SLAM (Mur-Artal et al., T-RO 2015, §IV): a
/// homography (planar scene, or little parallax) and an epipolar model (general scene) are estimated side by side,
/// each in the one RANSAC, and scored on every correspondence by
///   S_M = Σᵢ ρ_M(d²ᵢ,₁₂/σ²) + ρ_M(d²ᵢ,₂₁/σ²),  ρ_M(χ²) = Γ − χ² if χ² < T_M else 0,
/// with the transfer errors for H and the point-to-epipolar-line distances for E, T_H = 5.99, T_F = 3.84 (χ² at 95 %
/// with 2 and 1 degrees of freedom) and Γ = T_H so both scores are in the same units. The homography wins when
/// R_H = S_H / (S_H + S_F) > 0.45; its motion is then the decomposition (homography.hpp) that puts the most inliers
/// in front of both cameras, the epipolar one's the decomposition of E (essential.hpp). Either way the scale-free map
/// follows (two_view.hpp: ‖t‖ = 1, points in camera 1's frame with their statuses).
///
/// Everything works on unit bearings (any central camera, rays beyond 90° included): the homography f₂ ∝ H·f₁, the
/// essential matrix and both scores measure errors on the bearings' tangent planes, in tangent units (≈ radians:
/// pixels / focal length for a pinhole), which is σ's unit too. Only the fundamental matrix lives on the plane z = 1
/// (bearings further than max_angle from the axis sit out its fit).
/// A homography that explains at least planar_support (75 %) of the epipolar model's inliers is chosen too: the
/// scene is then planar for E as well, which inherits the plane's two-fold ambiguity without showing it.
/// The epipolar model is the 5-point essential matrix on bearings, or the 7/8-point fundamental matrix on the plane
/// z = 1 (then projected to the nearest essential matrix), which is what the fundamental matrix is for a calibrated
/// camera.
/// Status: ok; low_parallax (the inliers' median parallax below min_parallax, or a homography without translation:
/// pure rotation; the rotation is returned); degenerate (neither model found, or a homography whose two best
/// decompositions both keep most points in front — the views cannot tell them apart yet: initialise on a later
/// frame); too_few_matches (fewer than 8 correspondences, or fewer than 5 inliers in front); invalid_input (bad
/// parameters).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/geometry/essential.hpp"
#include "rayslam/geometry/fundamental.hpp"
#include "rayslam/geometry/homography.hpp"
#include "rayslam/geometry/ransac.hpp"
#include "rayslam/geometry/two_view.hpp"

namespace rayslam {
namespace geometry {

enum class TwoViewModel { essential, fundamental, homography };

inline const char* to_string(TwoViewModel m) {
  switch (m) {
    case TwoViewModel::essential: return "essential";
    case TwoViewModel::fundamental: return "fundamental";
    case TwoViewModel::homography: return "homography";
  }
  return "unknown";
}

struct TwoViewInitParams {
  double sigma = 1.0 / 500;                         ///< observation noise, tangent units (≈ rad)
  TwoViewModel epipolar = TwoViewModel::essential;  ///< essential (5-point, bearings) or fundamental (7/8-point, z = 1)
  double homography_ratio = 0.45;                   ///< R_H above which the homography is chosen
  double max_ambiguity = 0.75;  ///< a homography's second decomposition may keep at most this fraction of the best's
  /// The homography is also chosen when its inliers are at least this fraction of the epipolar model's.
  double planar_support = 0.75;
  double max_angle = 80 * M_PI / 180;  ///< rad from the axis: bearings beyond sit out the fundamental matrix's fit
  double confidence = 0.999;           ///< RANSAC (the thresholds come from σ: √T_H·σ and √T_F·σ)
  /// Draws of each RANSAC at most; the homography's also stop at those that find a clean sample among the epipolar
  /// model's inliers (a planar scene's homography has about as many).
  int max_iterations = 2000;
  std::uint64_t seed = 0x5eed;
  double min_parallax = 1.0 * M_PI / 180;  ///< rad, as RelativePoseParams
  TriangulationParams<double> triangulation{};
  bool refine = true;  ///< the epipolar model's pose refined as estimate_relative_pose does (two_view.hpp)
  solve::SolverOptions solver = RelativePoseParams{}.solver;
};

struct TwoViewInitialisation {
  RelativePose pose;  ///< T_21 (‖t‖ = 1), inliers in front, the map; pose.E = [t]×·R/‖·‖ of the chosen motion
  TwoViewModel model = TwoViewModel::essential;
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();  ///< on bearings, f₂ ∝ H·f₁ (zero when none was found)
  Eigen::Matrix3d epipolar = Eigen::Matrix3d::Zero();  ///< the epipolar model's E (or F on the plane z = 1)
  Eigen::Vector3d plane_normal = Eigen::Vector3d::Zero();  ///< homography: the plane nᵀ·X₁ = d in camera 1
  double plane_distance = std::numeric_limits<double>::quiet_NaN();  ///< in units of ‖t‖ = 1
  double score_homography = 0, score_epipolar = 0;
  double homography_ratio = 0;  ///< R_H = S_H / (S_H + S_F)
  int homography_inliers = 0, epipolar_inliers = 0;
  int second_best_front = 0;  ///< homography: points in front under the runner-up decomposition
  /// Homography: the runner-up decomposition's motion (‖t‖ = 1) and plane — with status degenerate, the two between
  /// which a third view decides.
  lie::SE3d alternative_T_21;
  Eigen::Vector3d alternative_plane_normal = Eigen::Vector3d::Zero();
};

namespace detail {

constexpr double chi2_homography = 5.991, chi2_epipolar = 3.841;

inline double score_term(double chi2, double bound) { return chi2 < bound ? chi2_homography - chi2 : 0.0; }

/// ORB-SLAM's score of H: the transfer errors both ways, on the bearings' tangent planes.
inline double homography_score(const HomographyModel& m, const std::vector<Eigen::Vector3d>& f1,
                               const std::vector<Eigen::Vector3d>& f2, double inv_s2) {
  double s = 0;
  for (std::size_t i = 0; i < f1.size(); ++i) {
    double f, b;
    homography_transfer_errors2(m, f1[i], f2[i], &f, &b);
    s += score_term(f * inv_s2, chi2_homography) + score_term(b * inv_s2, chi2_homography);
  }
  return s;
}

/// ORB-SLAM's score of E: each bearing's squared distance (sin² of the angle) to its epipolar plane, both ways.
inline double epipolar_score(const Eigen::Matrix3d& E, const std::vector<Eigen::Vector3d>& f1,
                             const std::vector<Eigen::Vector3d>& f2, double inv_s2) {
  double s = 0;
  for (std::size_t i = 0; i < f1.size(); ++i) {
    const Eigen::Vector3d l2 = E * f1[i], l1 = E.transpose() * f2[i];
    const double e = f2[i].dot(l2);
    const double n2 = l2.squaredNorm(), n1 = l1.squaredNorm();
    if (!(n1 > 0 && n2 > 0) || !std::isfinite(e)) continue;
    s += score_term(e * e / n2 * inv_s2, chi2_epipolar) + score_term(e * e / n1 * inv_s2, chi2_epipolar);
  }
  return s;
}


}  // namespace detail

/// Initialises two views from unit bearings f1[i] ↔ f2[i], choosing between the homography and the epipolar model.
inline TwoViewInitialisation initialize_two_view(const std::vector<Eigen::Vector3d>& f1,
                                                 const std::vector<Eigen::Vector3d>& f2,
                                                 const TwoViewInitParams& prm = {}) {
  RAYSLAM_CHECK(f1.size() == f2.size(), "initialize_two_view: " << f1.size() << " bearings against " << f2.size());
  TwoViewInitialisation out;
  RelativePose& pose = out.pose;
  const std::size_t n = f1.size();
  pose.points.assign(n, Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
  pose.point_status.assign(n, Status::invalid_input);
  pose.inliers.assign(n, 0);
  if (!(std::isfinite(prm.sigma) && prm.sigma > 0) || !(prm.max_angle > 0 && prm.max_angle < M_PI / 2) ||
      !(prm.homography_ratio >= 0 && prm.homography_ratio <= 1) || !(prm.planar_support > 0) || !(prm.max_ambiguity > 0 && prm.max_ambiguity <= 1) ||
      prm.epipolar == TwoViewModel::homography) {
    pose.status = Status::invalid_input;
    return out;
  }
  if (n < 8) {
    pose.status = Status::too_few_matches;
    return out;
  }
  const std::vector<Eigen::Vector3d> u1 = detail::unit_bearings(f1), u2 = detail::unit_bearings(f2);
  RansacParams rp;
  rp.confidence = prm.confidence;
  rp.max_iterations = prm.max_iterations;
  rp.seed = prm.seed;
  const double inv_s2 = 1 / (prm.sigma * prm.sigma);

  rp.threshold = std::sqrt(detail::chi2_epipolar) * prm.sigma;
  RansacResult<Eigen::Matrix3d> re;
  re.status = Status::too_few_matches;
  if (prm.epipolar == TwoViewModel::essential) {
    re = ransac(EssentialEstimator(u1, u2), rp);
  } else {
    // The fundamental matrix on the plane z = 1 (bearings within max_angle of the axis).
    const double min_z = std::cos(prm.max_angle);
    std::vector<Eigen::Vector2d> x1, x2;
    for (std::size_t i = 0; i < n; ++i)
      if (u1[i].allFinite() && u2[i].allFinite() && u1[i].z() > min_z && u2[i].z() > min_z)
        x1.push_back(u1[i].hnormalized()), x2.push_back(u2[i].hnormalized());
    const RansacResult<Eigen::Matrix3d> rf =
        x1.size() >= 8 ? ransac(FundamentalEstimator(x1, x2), rp) : RansacResult<Eigen::Matrix3d>{};
    re.status = x1.size() >= 8 ? rf.status : Status::too_few_matches;
    re.iterations = rf.iterations;
    re.inliers.assign(n, 0);
    if (rf.status == Status::ok) {
      re.model = nearest_essential(rf.model);  // F on the calibrated plane is E up to its singular values
      // The inliers among every correspondence, wide-angle ones included, by the Sampson error on the bearings.
      const double t2 = rp.threshold * rp.threshold;
      re.num_inliers = 0;
      for (std::size_t i = 0; i < n; ++i) {
        re.inliers[i] = sampson_error2(re.model, u1[i], u2[i]) <= t2;
        re.num_inliers += re.inliers[i];
      }
    }
  }
  // The homography second, with the draws that would find a clean 4-point sample among the epipolar inliers: a
  // planar scene's homography has about as many, and a 3D scene's must not run to the cap.
  rp.threshold = std::sqrt(detail::chi2_homography) * prm.sigma;
  if (re.status == Status::ok) {
    const int needed = ransac_samples_needed(double(re.num_inliers) / double(n), HomographyEstimator<>::sample_size,
                                             prm.confidence, prm.max_iterations);
    rp.max_iterations = std::min(prm.max_iterations, std::max(20, needed));  // (≥ 20: a draw may be degenerate)
  }
  const RansacResult<HomographyModel> rh = ransac(HomographyEstimator<Eigen::Vector3d>(u1, u2), rp);
  pose.iterations = rh.iterations + re.iterations;
  const bool have_h = rh.status == Status::ok, have_e = re.status == Status::ok;
  if (!have_h && !have_e) {
    pose.status = Status::degenerate;
    return out;
  }
  if (have_h) out.H = rh.model.H, out.homography_inliers = rh.num_inliers;
  if (have_e) out.epipolar = re.model, out.epipolar_inliers = re.num_inliers;
  out.score_homography = have_h ? detail::homography_score(rh.model, u1, u2, inv_s2) : 0;
  out.score_epipolar = have_e ? detail::epipolar_score(re.model, u1, u2, inv_s2) : 0;
  const double total = out.score_homography + out.score_epipolar;
  out.homography_ratio = total > 0 ? out.score_homography / total : (have_h ? 1.0 : 0.0);
  // A homography that explains nearly every epipolar inlier means a planar (or rotation-dominated) scene, where E
  // inherits the plane's two-fold ambiguity without a way to see it: the homography's decomposition judges it.
  const bool planar = have_h && have_e && rh.num_inliers >= prm.planar_support * re.num_inliers;
  const bool use_h = have_h && (!have_e || planar || out.homography_ratio > prm.homography_ratio);
  out.model = use_h ? TwoViewModel::homography : prm.epipolar;

  RelativePoseParams mp;
  mp.min_parallax = prm.min_parallax;
  mp.triangulation = prm.triangulation;
  mp.ransac.threshold = std::sqrt(detail::chi2_epipolar) * prm.sigma;
  mp.solver = prm.solver;
  if (!use_h) {
    pose.inliers = re.inliers;
    Eigen::Matrix3d R;
    Eigen::Vector3d t;
    if (decompose_essential(re.model, u1.data(), u2.data(), re.inliers.data(), int(n), &R, &t) <
        EssentialEstimator::sample_size) {
      pose.status = Status::too_few_matches;
      return out;
    }
    pose.E = essential_from_motion(R, t);
    if (prm.refine) detail::refine_relative_pose_inliers(EssentialEstimator(u1, u2), mp, u1, u2, &R, &t, &pose);
    detail::build_two_view_map(R, t, u1, u2, mp, &pose);
    return out;
  }
  pose.inliers = rh.inliers;
  HomographyMotion motions[8];
  const int nm = decompose_homography(rh.model.H, motions);
  if (nm == 0) {
    pose.status = Status::degenerate;
    return out;
  }
  if (nm == 1) {  // a rotation: no translation to observe
    pose.T_21 = lie::SE3d(Eigen::Quaterniond(motions[0].R).normalized(), Eigen::Vector3d::Zero());
    pose.E.setZero();
    pose.num_inliers = rh.num_inliers;
    pose.status = Status::low_parallax;
    return out;
  }
  int best = -1, second = -1, front_best = 0, front_second = 0;
  for (int m = 0; m < nm; ++m) {
    const double tn = motions[m].t.norm();
    if (!(tn > 0)) continue;
    const Eigen::Vector3d t = motions[m].t / tn;
    int front = 0;
    for (std::size_t i = 0; i < n; ++i) front += pose.inliers[i] && in_front_of_both(motions[m].R, t, u1[i], u2[i]);
    if (front > front_best) {
      front_second = front_best, second = best, front_best = front, best = m;
    } else if (front > front_second) {
      front_second = front, second = m;
    }
  }
  out.second_best_front = front_second;
  if (second >= 0) {
    out.alternative_T_21 = lie::SE3d(Eigen::Quaterniond(motions[second].R).normalized(), motions[second].t.normalized());
    out.alternative_plane_normal = motions[second].n;
  }
  if (best < 0 || front_best < EssentialEstimator::sample_size) {
    pose.status = Status::too_few_matches;
    return out;
  }
  const HomographyMotion& hm = motions[best];
  const double tn = hm.t.norm();
  const Eigen::Vector3d t = hm.t / tn;
  out.plane_normal = hm.n;
  out.plane_distance = 1 / tn;
  pose.E = essential_from_motion(hm.R, t);
  detail::build_two_view_map(hm.R, t, u1, u2, mp, &pose);
  if (pose.status == Status::ok && front_second > prm.max_ambiguity * front_best) pose.status = Status::degenerate;
  return out;
}

}  // namespace geometry
}  // namespace rayslam
