// rayslam.pgo and rayslam.ate: the rayslam-pgo and rayslam-ate programs as functions returning the dict of their
// JSON line (plus the optimised poses / nothing else), on files or on arrays.
#include <cstdint>
#include <string>
#include <vector>

#include "arrays.hpp"
#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/io/g2o.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/io/pose_graph_report.hpp"

namespace rayslam_py {
namespace {

using namespace rayslam;

nb::dict pgo(const std::string& path, const std::string& residual, const std::string& init, const std::string& solver,
             const std::string& method, int max_iters, const std::string& robust, const std::string& out) {
  io::PoseGraphRunArgs args;
  args.path = path;
  args.residual = residual;
  args.init = init;
  args.solver = solver;
  args.method = method;
  args.max_iters = max_iters;
  args.robust = robust;
  args.out = out;
  nb::dict d;
  double* poses = nullptr;
  {
    nb::gil_scoped_release release;
    const io::PoseGraphReport rep = io::run_pose_graph_file(args);
    nb::gil_scoped_acquire acquire;
    rep.for_each_field([&](const char* name, const auto& value) { d[name] = value; });
    const auto& T = rep.result.poses;
    d["T_WC"] = new_array<double>({T.size(), 7}, &poses);
    for (std::size_t k = 0; k < T.size(); ++k)
      for (int c = 0; c < 7; ++c) poses[7 * k + c] = T[k].params()[c];
  }
  return d;
}

/// A trajectory file as rayslam-ate reads it: the format named or detected, sorted with duplicate times dropped unless
/// strict.
std::vector<StampedPose> read_file(const std::string& path, const std::string& format, bool strict) {
  io::TrajectoryReadOptions opt;
  opt.format = io::trajectory_format_from_string(format);
  opt.order = strict ? io::TimestampOrder::strict : io::TimestampOrder::sort_and_dedupe;
  return io::read_trajectory(path, opt);
}

/// A trajectory argument: a file path (str) or an (N, 8) array of TUM rows [t, tx, ty, tz, qx, qy, qz, qw].
std::vector<StampedPose> trajectory(const char* name, nb::handle h, const std::string& format, bool strict) {
  if (nb::isinstance<nb::str>(h)) {
    return read_file(nb::cast<std::string>(h), format, strict);
  }
  In a;
  if (!nb::try_cast(h, a))
    throw nb::type_error((std::string("ate: argument '") + name + "' must be a file path or an (N, 8) array").c_str());
  arg("ate", name, a).cpu().dtype({Kind::f32, Kind::f64}).shape({-1, 8}, "(N, 8) [t, tx, ty, tz, qx, qy, qz, qw]");
  std::vector<StampedPose> t(a.shape(0));
  for (std::size_t k = 0; k < t.size(); ++k) {
    double v[8];
    for (std::size_t c = 0; c < 8; ++c)
      v[c] = kind_of(a.dtype()) == Kind::f32 ? double(*element<const float>(a, {k, c})) : *element<const double>(a, {k, c});
    Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    if (!(q.norm() > 0.5 && q.norm() < 2.0 && std::isfinite(q.norm())))
      throw nb::value_error((std::string("ate: argument '") + name + "' row " + std::to_string(k) +
                             " has no unit quaternion (qx, qy, qz, qw)")
                                .c_str());
    q.normalize();
    t[k].timestamp = v[0];
    t[k].T_WC = lie::SE3d(lie::SO3d(q), Eigen::Vector3d(v[1], v[2], v[3]));
  }
  if (strict)
    for (std::size_t k = 1; k < t.size(); ++k)
      if (!(t[k].timestamp > t[k - 1].timestamp))
        throw nb::value_error((std::string("ate: argument '") + name + "' timestamps do not increase at row " +
                               std::to_string(k))
                                  .c_str());
  return t;
}

nb::dict ate(nb::handle gt_in, nb::handle est_in, const std::string& align, double max_dt, int rpe_delta,
             const std::string& format, const std::string& est_format, bool strict) {
  if (rpe_delta < 1) throw nb::value_error("ate: rpe_delta must be at least 1");
  if (!(max_dt >= 0)) throw nb::value_error("ate: max_dt must be non-negative");
  const auto gt = trajectory("gt", gt_in, format, strict);
  const auto est = trajectory("est", est_in, est_format, strict);
  const auto mode = eval::alignment_from_string(align);
  const auto r = eval::trajectory_ate(gt, est, mode, max_dt);
  nb::dict d;
  d["pairs"] = r.pairs;
  d["rmse"] = r.error.rmse;
  d["mean"] = r.error.mean;
  d["median"] = r.error.median;
  d["max"] = r.error.max;
  d["scale"] = r.scale;
  d["align"] = align;
  d["rpe_delta"] = rpe_delta;
  try {
    const auto rpe = eval::trajectory_rpe(gt, est, rpe_delta, mode, max_dt);
    d["rpe_pairs"] = rpe.pairs;
    d["rpe_trans_rmse"] = rpe.translation.rmse;
    d["rpe_rot_rmse"] = rpe.rotation.rmse;
    d["status"] = "ok";
  } catch (const Error&) {
    d["rpe_pairs"] = 0;
    d["rpe_trans_rmse"] = nb::none();
    d["rpe_rot_rmse"] = nb::none();
    d["status"] = "no_rpe_pairs";
  }
  return d;
}

Out read_trajectory(const std::string& path, const std::string& format, bool strict) {
  const auto t = read_file(path, format, strict);
  double* d;
  Out a = new_array<double>({t.size(), 8}, &d);
  for (std::size_t k = 0; k < t.size(); ++k) {
    d[8 * k] = t[k].timestamp;
    for (int c = 0; c < 7; ++c) d[8 * k + 1 + std::size_t(c)] = t[k].T_WC.params()[c];
  }
  return a;
}

}  // namespace

void bind_tools(nb::module_& m) {
  m.def("read_trajectory", &read_trajectory, nb::arg("path"), nb::kw_only(), nb::arg("format") = "auto",
        nb::arg("strict") = false,
        "Reads a trajectory file (TUM, EuRoC, KITTI, index; auto-detected) into (N, 8) TUM rows "
        "[t, tx, ty, tz, qx, qy, qz, qw], camera to world, sorted by time (duplicate times dropped unless strict).");
  m.def("pgo", &pgo, nb::arg("path"), nb::kw_only(), nb::arg("residual") = "geodesic", nb::arg("init") = "auto",
        nb::arg("solver") = "default", nb::arg("method") = "auto", nb::arg("max_iters") = 100,
        nb::arg("robust") = "none", nb::arg("out") = "",
        "Optimises the SE(3) pose graph of a g2o file as rayslam-pgo does; returns its JSON fields as a dict plus "
        "T_WC, the optimised poses (N, 7) [t, q]. out: a g2o file to write (atomically).");
  m.def("ate", &ate, nb::arg("gt"), nb::arg("est"), nb::kw_only(), nb::arg("align") = "sim3",
        nb::arg("max_dt") = 0.02, nb::arg("rpe_delta") = 1, nb::arg("format") = "auto",
        nb::arg("est_format") = "auto", nb::arg("strict") = false,
        "ATE and RPE as rayslam-ate computes them (TUM association within max_dt, alignment sim3|se3|none); gt and "
        "est are trajectory files or (N, 8) arrays of TUM rows [t, tx, ty, tz, qx, qy, qz, qw]. Returns a dict.");
}

}  // namespace rayslam_py
