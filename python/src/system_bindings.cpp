// rayslam.System from Python: the C++ slam::System over a predictor written in Python (any object with mono(frame)
// and pair(i, j) returning arrays), its configuration, and the synthetic network as a predictor.
//
// Threads: process() releases the GIL; each predictor call takes it (also from the asynchronous backend thread).
// An exception the predictor raises propagates with its traceback and leaves the System usable; bad shapes or NaN
// in a prediction are the C++ checks' ValueError. The System is destroyed with the GIL released, so a backend
// thread waiting for the GIL can finish.
#include <memory>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <nanobind/stl/pair.h>
#include <nanobind/stl/vector.h>

#include "arrays.hpp"
#include "rayslam/slam.hpp"
#include "rayslam/synth/network.hpp"
#include "rayslam/synth/predictor.hpp"

namespace rayslam_py {
namespace {

using namespace rayslam;

/// A prediction array (any float dtype, shape (H, W, k) or (H·W, k) or, for k = 1, (H, W) / (H·W,)) into `out`.
void fill(const char* who, const char* name, nb::handle h, int W, int H, int k, std::vector<float>& out) {
  In a;
  if (!nb::try_cast(h, a))
    throw nb::type_error((std::string(who) + ": '" + name + "' is not an array (NumPy, or a tensor with DLPack)").c_str());
  const auto x = arg(who, name, a);
  x.cpu().dtype({Kind::f32, Kind::f64, Kind::f16});
  const std::size_t n = std::size_t(W) * std::size_t(H);
  std::size_t total = 1;
  for (std::size_t d = 0; d < a.ndim(); ++d) total *= a.shape(d);
  const bool shape_ok = total == n * std::size_t(k) && a.ndim() >= 1 && a.ndim() <= 3 &&
                        (a.ndim() == 1 ? k == 1 : a.shape(a.ndim() - 1) == std::size_t(k) || (k == 1 && a.ndim() == 2));
  if (!shape_ok)
    x.value_error("has shape " + shape_string(a) + ", expected (" + std::to_string(H) + ", " + std::to_string(W) +
                  (k > 1 ? ", " + std::to_string(k) : std::string()) + ")");
  x.contiguous();
  out.resize(n * std::size_t(k));
  const Kind kd = kind_of(a.dtype());
  for (std::size_t i = 0; i < out.size(); ++i)
    out[i] = kd == Kind::f32   ? static_cast<const float*>(a.data())[i]
             : kd == Kind::f64 ? float(static_cast<const double*>(a.data())[i])
                               : float(static_cast<const Eigen::half*>(a.data())[i]);
}

/// A prediction from a dict (or any mapping) with X, C, D, Q.
ImagePrediction to_prediction(const char* who, nb::handle p, int W, int H) {
  ImagePrediction out;
  out.width = W;
  out.height = H;
  auto field = [&](const char* k) -> nb::object {
    try {
      return p[k];
    } catch (const nb::python_error&) {
      throw nb::type_error((std::string(who) + ": the prediction needs keys X, C, D and Q (missing '" + k + "')").c_str());
    }
  };
  fill(who, "X", field("X"), W, H, 3, out.X);
  fill(who, "C", field("C"), W, H, 1, out.C);
  fill(who, "D", field("D"), W, H, ImagePrediction::desc_dim, out.D);
  fill(who, "Q", field("Q"), W, H, 1, out.Q);
  return out;
}

/// The predictor slam::System calls: a Python object's mono(frame) → dict, pair(i, j) → (dict ii, dict ji).
struct PyPredictor {
  nb::object obj;
  int width = 0, height = 0;

  ImagePrediction mono(int frame) {
    nb::gil_scoped_acquire gil;
    return to_prediction("predictor.mono", obj.attr("mono")(frame), width, height);
  }
  PairPrediction pair(int i, int j) {
    nb::gil_scoped_acquire gil;
    nb::object r = obj.attr("pair")(i, j);
    if (!nb::isinstance<nb::tuple>(r) && !nb::isinstance<nb::list>(r))
      throw nb::type_error("predictor.pair: must return a pair (ii, ji) of predictions");
    if (nb::len(r) != 2) throw nb::type_error("predictor.pair: must return a pair (ii, ji) of predictions");
    PairPrediction p;
    p.ii = to_prediction("predictor.pair (ii)", r[0], width, height);
    p.ji = to_prediction("predictor.pair (ji)", r[1], width, height);
    return p;
  }
};

/// A prediction as a dict of NumPy arrays (X (H, W, 3), C (H, W), D (H, W, 24), Q (H, W)).
nb::dict to_dict(ImagePrediction&& p) {
  nb::dict d;
  auto put = [&](const char* k, std::vector<float>& v, std::vector<std::size_t> shape) {
    float* data;
    Out a = new_array<float>(shape, &data);
    std::copy(v.begin(), v.end(), data);
    d[k] = a;
  };
  const std::size_t W = std::size_t(p.width), H = std::size_t(p.height);
  put("X", p.X, {H, W, 3});
  put("C", p.C, {H, W});
  put("D", p.D, {H, W, 24});
  put("Q", p.Q, {H, W});
  return d;
}

nb::object sim3_row(const lie::Sim3d& T) {
  double* d;
  Out a = new_array<double>({8}, &d);
  for (int c = 0; c < 8; ++c) d[c] = T.params()[c];
  return nb::cast(a);
}

/// The System of one residual model behind one interface; policy "seq" runs one thread, "par" `threads`.
class SystemBase {
 public:
  virtual ~SystemBase() = default;
  virtual slam::FrameResult process(int frame, double t) = 0;
  virtual std::vector<slam::FramePose> frame_poses() const = 0;
  virtual std::vector<slam::KeyframeInfo> keyframes() const = 0;
  virtual slam::DenseMap dense_map(float threshold) const = 0;
  virtual slam::SystemState state() const = 0;
  virtual void wait_backend() = 0;
};

template <class Model>
class SystemOf final : public SystemBase {
 public:
  SystemOf(PyPredictor& pred, const slam::SystemConfig& cfg, const Model& model, int threads)
      : pool_(threads), sys_(pred, cfg, model, exec::Par(pool_)) {}
  slam::FrameResult process(int frame, double t) override { return sys_.process(frame, t); }
  std::vector<slam::FramePose> frame_poses() const override { return sys_.frame_poses(); }
  std::vector<slam::KeyframeInfo> keyframes() const override { return sys_.keyframes(); }
  slam::DenseMap dense_map(float threshold) const override { return sys_.dense_map(threshold); }
  slam::SystemState state() const override { return sys_.state(); }
  void wait_backend() override { sys_.wait_backend(); }

 private:
  exec::ThreadPool pool_;
  slam::System<PyPredictor, Model, exec::Par> sys_;
};

class PySystem {
 public:
  PySystem(slam::SystemConfig cfg, nb::object predictor, const std::string& policy, int threads, nb::object camera) {
    if (policy != "seq" && policy != "par")
      throw nb::value_error(("System: policy must be 'seq' or 'par', not '" + policy + "'").c_str());
    if (!nb::hasattr(predictor, "mono") || !nb::hasattr(predictor, "pair"))
      throw nb::type_error("System: the predictor needs mono(frame) and pair(i, j) methods");
    pred_ = std::make_unique<PyPredictor>();
    pred_->obj = std::move(predictor);
    pred_->width = cfg.width;
    pred_->height = cfg.height;
    const int n = policy == "seq" ? 1 : std::max(1, threads > 0 ? threads : int(std::thread::hardware_concurrency()));
    if (camera.is_none()) {
      sys_ = std::make_unique<SystemOf<residual::RayDistance<double>>>(*pred_, cfg, residual::RayDistance<double>{}, n);
    } else {
      const auto k = nb::cast<std::vector<double>>(camera);
      if (k.size() != 4) throw nb::value_error("System: camera must be (fx, fy, cx, cy)");
      residual::PixelLogDepth<double> model;
      model.cam = camera::Pinholed::make(k[0], k[1], k[2], k[3], cfg.width, cfg.height);
      sys_ = std::make_unique<SystemOf<residual::PixelLogDepth<double>>>(*pred_, cfg, model, n);
    }
  }
  ~PySystem() {
    nb::gil_scoped_release release;  // an asynchronous backend may be waiting for the GIL in a predictor call
    sys_.reset();
  }
  SystemBase& sys() { return *sys_; }

 private:
  std::unique_ptr<PyPredictor> pred_;
  std::unique_ptr<SystemBase> sys_;
};

/// synth::Network with the synth::Predictor it refers to.
struct SyntheticNetwork {
  std::unique_ptr<exec::ThreadPool> pool;  // renders and predictions on every core (the same numbers as on one)
  std::unique_ptr<synth::Predictor> predictor;
  std::unique_ptr<synth::Network> net;

  SyntheticNetwork(const In& poses, int width, int height, const std::string& noise, unsigned seed,
                   const std::string& camera, double units) {
    arg("SyntheticNetwork", "poses", poses).cpu().dtype({Kind::f64}).shape({-1, 7}, "(N, 7) [t, q]");
    std::vector<lie::SE3d> T;
    std::vector<Eigen::Vector3d> centres;
    for (std::size_t k = 0; k < poses.shape(0); ++k) {
      Eigen::Matrix<double, 7, 1> p;
      for (std::size_t c = 0; c < 7; ++c) p[Eigen::Index(c)] = *element<const double>(poses, {k, c});
      T.emplace_back(lie::Map<const lie::SE3d>(p.data()));
      centres.push_back(T.back().translation());
    }
    if (T.empty()) throw nb::value_error("SyntheticNetwork: no poses");
    if (camera != "pinhole" && camera != "fisheye")
      throw nb::value_error("SyntheticNetwork: camera must be 'pinhole' or 'fisheye'");
    const synth::ImagingModel cam = camera == "fisheye" ? synth::ImagingModel::fisheye(width, height, 0.45 * width, 1.5)
                                                        : synth::ImagingModel::pinhole(width, height, 0.8 * width);
    predictor = std::make_unique<synth::Predictor>(synth::Scene::around(centres, seed, 2.0), cam,
                                                   synth::NoiseModel::preset(noise), seed);
    pool = std::make_unique<exec::ThreadPool>(int(std::max(1u, std::thread::hardware_concurrency())));
    net = std::make_unique<synth::Network>(*predictor, std::move(T), units, pool.get());
  }
};

/// frame (N,), timestamp (N,) and T_WC (N, 8) of FramePose or KeyframeInfo records.
template <class Record>
nb::dict stamped_poses(const std::vector<Record>& v) {
  double *T, *t;
  std::int64_t* fr;
  nb::dict d;
  d["frame"] = new_array<std::int64_t>({v.size()}, &fr);
  d["timestamp"] = new_array<double>({v.size()}, &t);
  d["T_WC"] = new_array<double>({v.size(), 8}, &T);
  for (std::size_t k = 0; k < v.size(); ++k) {
    fr[k] = v[k].frame;
    t[k] = v[k].timestamp;
    for (int c = 0; c < 8; ++c) T[8 * k + std::size_t(c)] = v[k].T_WC.params()[c];
  }
  return d;
}

nb::dict frame_result(const slam::FrameResult& r) {
  nb::dict d;
  d["outcome"] = slam::to_string(r.outcome);
  d["reason"] = slam::to_string(r.reason);
  d["keyframe"] = r.keyframe;
  d["T_WC"] = sim3_row(r.T_WC);
  d["match_frac"] = r.tracking.match_frac;
  d["kf_match_frac"] = r.tracking.kf_match_frac;
  d["unique_frac"] = r.tracking.unique_frac;
  d["track_iterations"] = r.tracking.iterations;
  d["track_status"] = to_string(r.tracking.status);
  return d;
}

}  // namespace

void bind_system(nb::module_& m) {
  nb::class_<match::MatchParams>(m, "MatchParams", "Projective matching and refinement (MASt3R-SLAM §2).")
      .def(nb::init<>())
      .def_static("reference", &match::MatchParams::reference, "MASt3R-SLAM's matching exactly.")
      .def_rw("max_iter", &match::MatchParams::max_iter)
      .def_rw("lambda_init", &match::MatchParams::lambda_init)
      .def_rw("convergence_thresh", &match::MatchParams::convergence_thresh)
      .def_rw("dist_thresh", &match::MatchParams::dist_thresh)
      .def_rw("dist_thresh_rel", &match::MatchParams::dist_thresh_rel)
      .def_rw("radius", &match::MatchParams::radius)
      .def_rw("dilation_max", &match::MatchParams::dilation_max)
      .def_rw("keep_projective_within", &match::MatchParams::keep_projective_within)
      .def_rw("validate_after_refinement", &match::MatchParams::validate_after_refinement)
      .def_rw("reference_arithmetic", &match::MatchParams::reference_arithmetic)
      .def_rw("simd", &match::MatchParams::simd, "AVX2 refinement and projective LM where the CPU has them.");
  nb::class_<track::TrackParams>(m, "TrackParams", "IRLS tracking (MASt3R-SLAM §3).")
      .def(nb::init<>())
      .def_rw("max_iters", &track::TrackParams::max_iters)
      .def_rw("rel_error", &track::TrackParams::rel_error)
      .def_rw("delta_norm", &track::TrackParams::delta_norm)
      .def_rw("C_conf", &track::TrackParams::C_conf)
      .def_rw("Q_conf", &track::TrackParams::Q_conf)
      .def_rw("min_match_frac", &track::TrackParams::min_match_frac)
      .def_rw("simd", &track::TrackParams::simd, "AVX2 lanes for RayDistance where the CPU has them.");
  nb::class_<solve::DenseBackendParams>(m, "BackendParams", "The dense keyframe backend (MASt3R-SLAM §5).")
      .def(nb::init<>())
      .def_rw("max_iters", &solve::DenseBackendParams::max_iters)
      .def_rw("delta_norm", &solve::DenseBackendParams::delta_norm)
      .def_rw("C_conf", &solve::DenseBackendParams::C_conf)
      .def_rw("Q_conf", &solve::DenseBackendParams::Q_conf)
      .def_rw("window", &solve::DenseBackendParams::window)
      .def_rw("pinned", &solve::DenseBackendParams::pinned);
  nb::class_<slam::SystemConfig>(m, "SystemConfig", "The SLAM system's configuration (MASt3R-SLAM's defaults).")
      .def(nb::init<>())
      .def("use_tracking_departures", [](slam::SystemConfig& c) { slam::use_tracking_departures(c); },
           "rayslam-demo's three departures from the reference that keep large scenes tracked.")
      .def_rw("width", &slam::SystemConfig::width)
      .def_rw("height", &slam::SystemConfig::height)
      .def_rw("matching", &slam::SystemConfig::matching)
      .def_rw("tracking", &slam::SystemConfig::tracking)
      .def_rw("backend", &slam::SystemConfig::backend)
      .def_rw("keyframe_threshold", &slam::SystemConfig::keyframe_threshold)
      .def_rw("subpixel", &slam::SystemConfig::subpixel)
      .def_rw("edge_min_match_frac", &slam::SystemConfig::edge_min_match_frac)
      .def_rw("retrieval_k", &slam::SystemConfig::retrieval_k)
      .def_rw("retrieval_min_score", &slam::SystemConfig::retrieval_min_score)
      .def_rw("reloc_min_match_frac", &slam::SystemConfig::reloc_min_match_frac)
      .def_rw("reloc_strict", &slam::SystemConfig::reloc_strict)
      .def_rw("reloc_track_pose", &slam::SystemConfig::reloc_track_pose)
      .def_rw("reloc_last_keyframe", &slam::SystemConfig::reloc_last_keyframe)
      .def_rw("reloc_accept_tracked", &slam::SystemConfig::reloc_accept_tracked)
      .def_rw("reuse_keyframes", &slam::SystemConfig::reuse_keyframes)
      .def_rw("max_keyframes", &slam::SystemConfig::max_keyframes)
      .def_rw("map_conf_threshold", &slam::SystemConfig::map_conf_threshold)
      .def_rw("asynchronous", &slam::SystemConfig::asynchronous);

  nb::class_<PySystem>(m, "System",
                       "slam::System over a Python predictor: mono(frame) → dict X (H, W, 3), C (H, W), D (H, W, 24), "
                       "Q (H, W); pair(i, j) → (ii, ji), image i and image j both in frame i. camera=(fx, fy, cx, cy) "
                       "selects the calibrated residual (pixel + log-depth), else the ray residual.")
      .def(nb::init<slam::SystemConfig, nb::object, const std::string&, int, nb::object>(), nb::arg("config"),
           nb::arg("predictor"), nb::kw_only(), nb::arg("policy") = "par", nb::arg("threads") = 0,
           nb::arg("camera") = nb::none())
      .def(
          "process",
          [](PySystem& s, int frame, double t) {
            slam::FrameResult r;
            {
              nb::gil_scoped_release release;
              r = s.sys().process(frame, t);
            }
            return frame_result(r);
          },
          nb::arg("frame"), nb::arg("t"),
          "Tracks frame `frame` at time t (keyframes, loop edges, relocalisation as needed); returns its outcome.")
      .def(
          "frame_poses",
          [](PySystem& s) {
            const auto f = s.sys().frame_poses();
            nb::dict d = stamped_poses(f);
            std::int64_t* kf;
            d["keyframe"] = new_array<std::int64_t>({f.size()}, &kf);
            for (std::size_t k = 0; k < f.size(); ++k) kf[k] = f[k].keyframe;
            return d;
          },
          "Every processed frame: frame, timestamp, keyframe (−1: lost) and T_WC (N, 8) [t, q, s], current poses.")
      .def(
          "keyframes",
          [](PySystem& s) { return stamped_poses(s.sys().keyframes()); },
          "The keyframes: frame, timestamp, T_WC (K, 8).")
      .def(
          "dense_map",
          [](PySystem& s, float threshold) {
            slam::DenseMap m;
            {
              nb::gil_scoped_release release;
              m = s.sys().dense_map(threshold);
            }
            float *P, *C;
            std::int64_t* kf;
            nb::dict d;
            d["points"] = new_array<float>({m.size(), 3}, &P);
            d["conf"] = new_array<float>({m.size()}, &C);
            d["keyframe"] = new_array<std::int64_t>({m.size()}, &kf);
            for (std::size_t k = 0; k < m.size(); ++k) {
              for (int c = 0; c < 3; ++c) P[3 * k + std::size_t(c)] = m.points[k][c];
              C[k] = m.conf[k];
              kf[k] = m.keyframe[k];
            }
            return d;
          },
          nb::arg("conf_threshold") = -1.f,
          "World-frame points of the keyframe maps with C/N above the threshold (default: the config's).")
      .def(
          "wait_backend",
          [](PySystem& s) {
            nb::gil_scoped_release release;
            s.sys().wait_backend();
          },
          "Asynchronous mode: waits until the backend has run every queued keyframe.")
      .def(
          "state",
          [](PySystem& s) {
            const slam::SystemState st = s.sys().state();
            nb::dict d;
            d["mode"] = slam::to_string(st.mode);
            d["keyframes"] = int(st.keyframes.size());
            d["live_keyframes"] = st.live_keyframes;
            d["frames"] = st.frames;
            d["lost_frames"] = st.lost_frames;
            d["reloc_count"] = st.reloc_count;
            d["loop_edges"] = st.loop_edges;
            d["predict_s"] = st.timings.predict_s;
            d["frontend_s"] = st.timings.frontend_s;
            d["backend_s"] = st.timings.backend_s;
            d["backend_pending"] = st.backend_pending;
            return d;
          },
          "The mode, keyframe and frame counts, the backend's queue.");

  nb::class_<SyntheticNetwork>(m, "SyntheticNetwork",
                               "The synthetic MASt3R-like predictor rayslam-demo runs: a ray-cast room built around "
                               "the camera centres of `poses` (N, 7) [t, q] (camera to world), predictions with the "
                               "named noise ('none', 'default', 'heavy'), pointmaps in `units` per metre.")
      .def(nb::init<const In&, int, int, const std::string&, unsigned, const std::string&, double>(), nb::arg("poses"),
           nb::kw_only(), nb::arg("width") = 512, nb::arg("height") = 384, nb::arg("noise") = "default",
           nb::arg("seed") = 1u, nb::arg("camera") = "pinhole", nb::arg("units") = 1.0)
      .def(
          "mono",
          [](SyntheticNetwork& n, int f) {
            ImagePrediction p;
            {
              nb::gil_scoped_release release;
              p = n.net->mono(f);
            }
            return to_dict(std::move(p));
          },
          nb::arg("frame"), "Image `frame` against itself: dict X, C, D, Q.")
      .def(
          "pair",
          [](SyntheticNetwork& n, int i, int j) {
            PairPrediction p;
            {
              nb::gil_scoped_release release;
              p = n.net->pair(i, j);
            }
            return nb::make_tuple(to_dict(std::move(p.ii)), to_dict(std::move(p.ji)));
          },
          nb::arg("i"), nb::arg("j"), "Images i and j, both in frame i: (ii, ji).")
      .def_prop_ro("num_frames", [](const SyntheticNetwork& n) { return n.net->num_frames(); })
      .def_prop_ro(
          "camera",
          [](const SyntheticNetwork& n) {
            const auto& c = n.predictor->camera();
            return nb::make_tuple(c.fx, c.fy, c.cx, c.cy);
          },
          "The pinhole intrinsics (fx, fy, cx, cy) of the rendered images.");
}

}  // namespace rayslam_py
