// rayslam-ate — TUM-protocol trajectory errors between a ground truth and an estimate.
//
// rayslam-ate GT EST [--align sim3|se3|none] [--max-dt S] [--format auto|tum|euroc|kitti|index]
//             [--est-format auto|tum|euroc|kitti|index] [--rpe-delta N] [--strict]
// Timestamps are associated as TUM's associate.py does (max difference 0.02 s by default); unsorted stamps are
// sorted and duplicates dropped (reported on stderr) unless --strict. Progress on stderr; the last line of stdout is
// one JSON object: pairs, rmse, mean, median, max, scale, plus rpe_trans_rmse (m) and rpe_rot_rmse (rad), the
// formats read and status (also when the run fails: status "error" and the message). Each input is read once, so
// `-` (stdin), pipes and FIFOs work; --format auto says on stderr which format it detected and refuses a guess it
// cannot make (8 columns with nanosecond stamps and no header: EuRoC or TUM?).
// Exit codes: 0 ATE and RPE computed; 1 bad arguments or input (fewer than 3 associated poses, a stationary ground
// truth under sim3); 2 the ATE was computed but no pose pair lies --rpe-delta apart (RPE fields null,
// status no_rpe_pairs).
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>

#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/io/command_line.hpp"
#include "rayslam/io/json.hpp"
#include "rayslam/io/trajectory.hpp"

using namespace rayslam;

namespace {
const char* kUsage =
    "rayslam-ate GT EST [--align sim3|se3|none] [--max-dt S] [--format auto|tum|euroc|kitti|index] "
    "[--est-format auto|tum|euroc|kitti|index] [--rpe-delta N] [--strict]   (a file name '-' reads stdin)\n";

/// Reads one trajectory (a path, or '-' for stdin), once.
std::vector<io::StampedPose> read(const std::string& path, const std::string& fmt, bool strict) {
  io::TrajectoryReadOptions opt;
  opt.format = io::trajectory_format_from_string(fmt);
  opt.order = strict ? io::TimestampOrder::strict : io::TimestampOrder::sort_and_dedupe;
  io::TrajectoryReadInfo info;
  std::vector<io::StampedPose> t;
  if (path == "-") {
    t = io::parse_trajectory(std::cin, "<stdin>", opt, &info);
  } else {
    t = io::read_trajectory(path, opt, &info);
  }
  std::fprintf(stderr, "rayslam-ate: %s: %zu poses, format %s%s\n", path.c_str(), t.size(), io::to_string(info.format),
               opt.format == io::TrajectoryFormat::automatic ? " (detected)" : "");
  if (info.dropped) std::fprintf(stderr, "rayslam-ate: %s: dropped %d duplicate timestamps\n", path.c_str(), info.dropped);
  return t;
}
}  // namespace

int main(int argc, char** argv) {
  try {
    std::string gt_path, est_path, align = "sim3", fmt = "auto", est_fmt = "auto";
    double max_dt = 0.02;
    int delta = 1;
    bool strict = false;
    const std::vector<std::string> formats = {"auto", "tum", "euroc", "kitti", "index"};
    io::CommandLine cl("rayslam-ate", kUsage);
    cl.choice("--align", &align, {"sim3", "se3", "none"})
        .real("--max-dt", &max_dt, 0.0, 1e9)
        .choice("--format", &fmt, formats)
        .choice("--est-format", &est_fmt, formats)
        .integer("--rpe-delta", &delta, 1, 1000000000)
        .flag("--strict", &strict)
        .positional("the ground-truth file GT", &gt_path)
        .positional("the estimate file EST", &est_path);
    if (!cl.parse(argc, argv)) return 0;
    RAYSLAM_CHECK(!(gt_path == "-" && est_path == "-"), "only one of GT and EST can be '-' (stdin)");
    const auto gt = read(gt_path, fmt, strict);
    const auto est = read(est_path, est_fmt, strict);
    const auto mode = eval::alignment_from_string(align);
    const auto r = eval::trajectory_ate(gt, est, mode, max_dt);
    std::fprintf(stderr, "rayslam-ate: %zu ground-truth poses, %zu estimated, %d associated (max dt %g s), align %s\n",
                 gt.size(), est.size(), r.pairs, max_dt, align.c_str());
    io::JsonObject j;
    j.add("pairs", r.pairs)
        .add("rmse", r.error.rmse)
        .add("mean", r.error.mean)
        .add("median", r.error.median)
        .add("max", r.error.max)
        .add("scale", r.scale)
        .add("align", align);
    std::string status = "ok";
    try {
      const auto rpe = eval::trajectory_rpe(gt, est, delta, mode, max_dt);
      j.add("rpe_pairs", rpe.pairs).add("rpe_trans_rmse", rpe.translation.rmse).add("rpe_rot_rmse", rpe.rotation.rmse);
    } catch (const Error& e) {
      std::fprintf(stderr, "rayslam-ate: %s\n", e.what());
      j.add("rpe_pairs", 0).null("rpe_trans_rmse").null("rpe_rot_rmse");
      status = "no_rpe_pairs";
    }
    j.add("rpe_delta", delta).add("status", status);
    std::printf("%s\n", j.str().c_str());
    return status == "ok" ? 0 : 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rayslam-ate: %s\n", e.what());
    std::printf("%s\n", io::JsonObject().add("status", "error").add("error", e.what()).str().c_str());
    return 1;
  }
}
