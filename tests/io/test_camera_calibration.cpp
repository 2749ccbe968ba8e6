// Camera calibrations from EuRoC sensor.yaml, Kalibr camchains (radtan, equidistant, ds) and plain text lines, the
// cameras made from them, and malformed files.
#include <doctest/doctest.h>

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "rayslam/io/camera_calibration.hpp"

using namespace rayslam;
using namespace rayslam::io;

namespace {

const char* kEurocSensor = R"(%YAML:1.0
# General sensor definitions.
sensor_type: camera
comment: VI-Sensor cam0 (MT9M034)

# Sensor extrinsics wrt. the body-frame.
T_BS:
  cols: 4
  rows: 4
  data: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
         0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
        -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
         0.0, 0.0, 0.0, 1.0]

# Camera specific definitions.
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [458.654, 457.296, 367.215, 248.375] #fu, fv, cu, cv
distortion_model: radial-tangential
distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
)";

const char* kTumViCamchain = R"(cam0:
  T_cam_imu:
  - [-0.9995250378696743, 0.0297569590787567, -0.008371122544, 0.047539606243]
  - [0.0075019185074052, -0.0291192218354131, -0.9995478074691, -0.047632458782]
  - [-0.0299722073, -0.9991329142, 0.0289006, -0.0312508]
  - [0.0, 0.0, 0.0, 1.0]
  camera_model: pinhole
  distortion_coeffs: [0.0034823894022493434, 0.0007150348452162257, -0.0020532361418706202,
    0.00020293673591811182]
  distortion_model: equidistant
  intrinsics: [190.97847715128717, 190.9733070521226, 254.93170605935475, 256.8974428996504]
  resolution: [512, 512]
  rostopic: /cam0/image_raw
cam1:
  camera_model: ds
  intrinsics: [-0.17, 0.59, 158.28, 158.27, 254.96, 256.90]
  distortion_model: none
  distortion_coeffs: []
  resolution: [512, 512]
cam2:
  camera_model: pinhole
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  distortion_model: radtan
  distortion_coeffs: [-0.28, 0.07, 0.0002, 0.00002]
  resolution: [752, 480]
)";

}  // namespace

TEST_CASE("camera calibration: EuRoC sensor.yaml gives its radial-tangential camera") {
  const auto cams = parse_camera_calibrations(kEurocSensor, "sensor.yaml");
  REQUIRE(cams.size() == 1);
  const auto& c = cams[0];
  CHECK(c.model == CameraModel::radial_tangential);
  CHECK(c.width == 752);
  CHECK(c.height == 480);
  REQUIRE(c.params.size() == 9);
  CHECK(c.params[0] == 458.654);
  CHECK(c.params[4] == -0.28340811);
  CHECK(c.params[7] == 1.76187114e-05);
  CHECK(c.params[8] == 0.0);  // k3 absent
  const auto cam = std::get<camera::RadialTangentiald>(make_camera<double>(c));
  CHECK(cam.k2 == 0.07395907);
  CHECK(cam.width == 752);
}

TEST_CASE("camera calibration: a Kalibr camchain gives every camera, equidistant, ds and radtan") {
  const auto cams = parse_camera_calibrations(kTumViCamchain, "camchain.yaml");
  REQUIRE(cams.size() == 3);
  CHECK(cams[0].name == "cam0");
  CHECK(cams[0].model == CameraModel::kannala_brandt);
  REQUIRE(cams[0].params.size() == 8);
  CHECK(cams[0].params[7] == 0.00020293673591811182);  // a list continued on the next line
  CHECK(cams[1].name == "cam1");
  CHECK(cams[1].model == CameraModel::double_sphere);
  // Kalibr's [xi, alpha, fu, fv, cu, cv] in the model's order (fx fy cx cy xi alpha).
  CHECK(cams[1].params == std::vector<double>{158.28, 158.27, 254.96, 256.90, -0.17, 0.59});
  CHECK(cams[2].model == CameraModel::radial_tangential);
  const auto kb = std::get<camera::KannalaBrandtf>(make_camera<float>(cams[0]));
  CHECK(kb.width == 512);
  const auto ds = std::get<camera::DoubleSphered>(make_camera<double>(cams[1]));
  CHECK(ds.alpha == 0.59);
}

TEST_CASE("camera calibration: plain lines, with and without a model word, and a resolution line") {
  const auto cams = parse_camera_calibrations(
      "# TUM RGB-D fr1\nresolution 640 480\n517.306408 516.469215 318.643040 255.313989 0.262383 -0.953104 -0.005358 "
      "0.002628 1.163314\n525 525 319.5 239.5\nequidistant 190 190 256 256 0.003 0.0007 -0.002 0.0002\n"
      "ds 158 158 255 257 -0.17 0.59\nradtan 400 400 320 240 -0.3 0.1 0 0\n",
      "calib.txt");
  REQUIRE(cams.size() == 5);
  CHECK(cams[0].model == CameraModel::radial_tangential);
  CHECK(cams[0].params[8] == 1.163314);
  CHECK(cams[1].model == CameraModel::pinhole);
  CHECK(cams[2].model == CameraModel::kannala_brandt);
  CHECK(cams[3].model == CameraModel::double_sphere);
  CHECK(cams[4].params.size() == 9);
  for (const auto& c : cams) CHECK((c.width == 640 && c.height == 480));
  const auto pin = std::get<camera::Pinholed>(make_camera<double>(cams[1]));
  CHECK(pin.cx == 319.5);
  // Without a resolution line the caller gives the size.
  const auto bare = parse_camera_calibrations("500 500 320 240\n", "bare.txt");
  CHECK_THROWS_AS(make_camera<double>(bare[0]), Error);
  CHECK(std::get<camera::Pinholed>(make_camera<double>(bare[0], 640, 480)).width == 640);
}

TEST_CASE("camera calibration: malformed and unsupported files are an Error naming the place") {
  const auto throws_with = [](const std::string& text, const std::string& what) {
    try {
      parse_camera_calibrations(text, "bad.yaml");
      FAIL("no error for: " << text);
    } catch (const Error& e) {
      const std::string m = e.what();
      CHECK_MESSAGE(m.find(what) != std::string::npos, m);
    }
  };
  throws_with("", "no camera calibration");
  throws_with("500 500 320\n", "3 numbers");
  throws_with("500 500 320 240 0.1 0.2\n", "6 numbers");
  throws_with("fov 500 500 320 240 0.9\n", "unknown camera model");
  throws_with("camera_model: omni\nintrinsics: [1, 2, 3, 4, 5]\n", "not supported");
  throws_with("camera_model: pinhole\nintrinsics: [1, 2, 3]\n", "bad.yaml:2");
  throws_with("intrinsics: [1, 2, 3, 4\n", "no closing");
  throws_with("intrinsics: [1, 2, x, 4]\n", "not a number");
  throws_with("intrinsics: [1, 2, 3, 4]\ndistortion_model: equidistant\ndistortion_coeffs: [1, 2]\n",
              "[k1, k2, k3, k4]");
  throws_with("intrinsics: [1, 2, 3, 4]\nresolution: [640.5, 480]\n", "resolution");
  throws_with("intrinsics: [1, 2, 3, 4]\ndistortion_model: fov\n", "not supported");
  throws_with("intrinsics: [1, 2, 3, 4]\ndistortion_coeffs: [0.1, 0, 0, 0]\n", "distortion model none");
  // Values the camera rejects: an Error from make_camera.
  const auto c = parse_camera_calibrations("-500 500 320 240\nresolution 64 48\n", "neg.txt");
  CHECK_THROWS_AS(make_camera<double>(c[0]), Error);
  CHECK_THROWS_AS(read_camera_calibrations("/nonexistent/calib.yaml"), Error);
}

TEST_CASE("camera calibration: read from a file") {
  const std::string path =
      (std::filesystem::temp_directory_path() / ("rayslam_sensor_" + std::to_string(::getpid()) + ".yaml")).string();
  {
    std::ofstream f(path);
    f << kEurocSensor;
  }
  const auto cams = read_camera_calibrations(path);
  std::remove(path.c_str());
  REQUIRE(cams.size() == 1);
  CHECK(cams[0].model == CameraModel::radial_tangential);
}
