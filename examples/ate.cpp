// rayslam-ate — TUM-protocol trajectory errors between a ground truth and an estimate.
//
// rayslam-ate GT EST [--align sim3|se3|none] [--max-dt S] [--format auto|tum|euroc|kitti|index]
//             [--est-format auto|tum|euroc|kitti|index] [--rpe-delta N] [--strict]
// Timestamps are associated as TUM's associate.py does (max difference 0.02 s by default); unsorted stamps are
// sorted and duplicates dropped (reported on stderr) unless --strict. Progress on stderr; the last line of stdout is
// one JSON object: pairs, rmse, mean, median, max, scale, plus rpe_trans_rmse (m) and rpe_rot_rmse (rad).
#include <cstdio>
#include <string>

#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/io/trajectory.hpp"

using namespace rayslam;

namespace {
const char* kUsage =
    "rayslam-ate GT EST [--align sim3|se3|none] [--max-dt S] [--format auto|tum|euroc|kitti|index] "
    "[--est-format auto|tum|euroc|kitti|index] [--rpe-delta N] [--strict]\n";
}  // namespace

int main(int argc, char** argv) {
  try {
    std::string gt_path, est_path, align = "sim3", fmt = "auto", est_fmt = "auto";
    double max_dt = 0.02;
    int delta = 1;
    bool strict = false;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto value = [&]() -> std::string {
        RAYSLAM_CHECK(i + 1 < argc, a << " needs a value");
        return argv[++i];
      };
      if (a == "--align") align = value();
      else if (a == "--max-dt") max_dt = std::stod(value());
      else if (a == "--format") fmt = value();
      else if (a == "--est-format") est_fmt = value();
      else if (a == "--rpe-delta") delta = std::stoi(value());
      else if (a == "--strict") strict = true;
      else if (a == "--help" || a == "-h") {
        std::printf("%s", kUsage);
        return 0;
      } else if (!a.empty() && a[0] == '-') {
        throw Error("unknown option '" + a + "' (try --help)");
      } else if (gt_path.empty()) {
        gt_path = a;
      } else if (est_path.empty()) {
        est_path = a;
      } else {
        throw Error("too many arguments (try --help)");
      }
    }
    RAYSLAM_CHECK(!gt_path.empty() && !est_path.empty(), "need GT and EST files\n" << kUsage);
    const auto order = strict ? io::TimestampOrder::strict : io::TimestampOrder::sort_and_dedupe;
    int dg = 0, de = 0;
    const auto gt = io::read_trajectory(gt_path, io::trajectory_format_from_string(fmt), order, &dg);
    const auto est = io::read_trajectory(est_path, io::trajectory_format_from_string(est_fmt), order, &de);
    if (dg) std::fprintf(stderr, "rayslam-ate: %s: dropped %d duplicate timestamps\n", gt_path.c_str(), dg);
    if (de) std::fprintf(stderr, "rayslam-ate: %s: dropped %d duplicate timestamps\n", est_path.c_str(), de);
    const auto mode = eval::alignment_from_string(align);
    const auto r = eval::trajectory_ate(gt, est, mode, max_dt);
    const auto rpe = eval::trajectory_rpe(gt, est, delta, mode, max_dt);
    std::fprintf(stderr, "rayslam-ate: %zu ground-truth poses, %zu estimated, %d associated (max dt %g s), align %s\n",
                 gt.size(), est.size(), r.pairs, max_dt, align.c_str());
    std::printf("{\"pairs\": %d, \"rmse\": %.9g, \"mean\": %.9g, \"median\": %.9g, \"max\": %.9g, \"scale\": %.9g, "
                "\"align\": \"%s\", \"rpe_pairs\": %d, \"rpe_trans_rmse\": %.9g, \"rpe_rot_rmse\": %.9g}\n",
                r.pairs, r.error.rmse, r.error.mean, r.error.median, r.error.max, r.scale, align.c_str(), rpe.pairs,
                rpe.translation.rmse, rpe.rotation.rmse);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rayslam-ate: %s\n", e.what());
    return 1;
  }
}
