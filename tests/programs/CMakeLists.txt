# Contract tests of the programs in build/bin (their command lines and JSON outputs are interfaces).
find_package(Python3 COMPONENTS Interpreter QUIET)
set(RUN ${CMAKE_CURRENT_SOURCE_DIR}/run_program.cmake)
set(DATA ${PROJECT_SOURCE_DIR}/../shared/data)
set(OUT ${CMAKE_CURRENT_BINARY_DIR}/demo_out)
add_test(NAME "program: rayslam-demo writes its outputs and JSON contract"
         COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-demo>
                 "-DARGS=--frames;12;--width;128;--height;96;--noise;none;--out;${OUT}"
                 "-DKEYS=frames;keyframes;lost_frames;tracked_fraction;lost_runs;longest_lost_run;reloc_count;loop_edges;ate_kf_m;ate_all_m;ate_held_m;ate_pairs;path_length_m;tracked_path_length_m;frontend_ms_per_frame;backend_ms_per_keyframe;non_network_ms_per_frame;status"
                 "-DEXPECT=frames=12;lost_frames=0;status=ok"
                 "-DFILES=${OUT}/keyframes.tum;${OUT}/frames.tum;${OUT}/map.ply;${OUT}/report.json;${OUT}/trajectory.svg"
                 -DOUTDIR=${OUT} -P ${RUN})
add_test(NAME "program: rayslam-demo rejects bad arguments"
         COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-demo> "-DARGS=--noise;loud" -DEXIT=1 -DKEYS= -P ${RUN})
if(EXISTS ${DATA}/trajectories/tum_rgbd/fr1_xyz_groundtruth.txt)
  set(TUM ${DATA}/trajectories/tum_rgbd)
  add_test(NAME "program: rayslam-ate on TUM fr1_xyz RGBD-SLAM (evo: rmse 0.013473)"
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-ate>
                   "-DARGS=${TUM}/fr1_xyz_groundtruth.txt;${TUM}/estimates_evo/freiburg1_xyz-rgbdslam.txt;--align;se3"
                   "-DKEYS=pairs;rmse;mean;median;max;scale" "-DEXPECT=pairs=786" -P ${RUN})
  add_test(NAME "program: rayslam-ate on the demo's output"
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-ate>
                   "-DARGS=${TUM}/fr1_xyz_groundtruth.txt;${OUT}/frames.tum" "-DKEYS=pairs;rmse;scale" -P ${RUN})
  set_tests_properties("program: rayslam-ate on the demo's output" PROPERTIES
                       DEPENDS "program: rayslam-demo writes its outputs and JSON contract")
endif()
if(EXISTS ${DATA}/posegraph/tinyGrid3D.g2o)
  add_test(NAME "program: rayslam-pgo on tinyGrid3D"
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-pgo> "-DARGS=${DATA}/posegraph/tinyGrid3D.g2o"
                   "-DKEYS=poses;edges;iterations;initial_sesync;final_sesync;final_chi2;time_s;status"
                   "-DEXPECT=status=ok" -P ${RUN})
endif()
# rayslam-ba on a generated problem, its own output read back, gtsam's real problems (when the test venv has them),
# and bad input.
if(TARGET rayslam-ba)
  set(BA_KEYS "cameras;points;observations;iterations;initial_cost;final_cost;time_s;status")
  set(BA_OUT ${CMAKE_CURRENT_BINARY_DIR}/ba_out)
  add_test(NAME "program: rayslam-ba solves a synthetic problem and writes BAL"
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-ba>
                   "-DARGS=synthetic:16:300:5;--loss;cauchy:2;--out;${BA_OUT}/solved.txt"
                   "-DKEYS=${BA_KEYS}" "-DEXPECT=cameras=16;status=ok" "-DFILES=${BA_OUT}/solved.txt"
                   -DOUTDIR=${BA_OUT} -P ${RUN})
  add_test(NAME "program: rayslam-ba reads its own output back (pcg solver)"
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-ba>
                   "-DARGS=${BA_OUT}/solved.txt;--solver;pcg;--max-iters;20" "-DKEYS=${BA_KEYS}"
                   "-DEXPECT=cameras=16;status=ok" -P ${RUN})
  set_tests_properties("program: rayslam-ba reads its own output back (pcg solver)" PROPERTIES
                       DEPENDS "program: rayslam-ba solves a synthetic problem and writes BAL")
  add_test(NAME "program: rayslam-ba rejects a missing file"
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-ba> "-DARGS=/nonexistent/problem.txt" -DEXIT=1
                   "-DKEYS=status;error" "-DEXPECT=status=error" -P ${RUN})
  add_test(NAME "program: rayslam-ba rejects a bad loss before reading"
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-ba> "-DARGS=synthetic:4:20;--loss;tukey:1"
                   -DEXIT=1 "-DKEYS=status" "-DEXPECT=status=error" -P ${RUN})
  if(RAYSLAM_GTSAM_DATA_DIR AND EXISTS ${RAYSLAM_GTSAM_DATA_DIR}/Balbianello.out)
    add_test(NAME "program: rayslam-ba on gtsam's Balbianello.out (Bundler)"
             COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-ba>
                     "-DARGS=${RAYSLAM_GTSAM_DATA_DIR}/Balbianello.out;--format;bundler;--out;${BA_OUT}/balbianello.out"
                     "-DKEYS=${BA_KEYS}" "-DEXPECT=cameras=5;points=544;status=ok" -P ${RUN})
    set_tests_properties("program: rayslam-ba on gtsam's Balbianello.out (Bundler)" PROPERTIES
                         DEPENDS "program: rayslam-ba solves a synthetic problem and writes BAL")
  endif()
endif()
# Stereo VO with local BA along EuRoC V1_02: every frame tracked, centimetre accuracy over 8 s (bench/RESULTS.md has
# the full run and the comparison without bundle adjustment).
if(TARGET rayslam-stereo-vo AND EXISTS ${DATA}/trajectories/euroc/full_csv/V1_02_medium_state_groundtruth_estimate0.csv)
  add_test(NAME "program: rayslam-stereo-vo tracks EuRoC V1_02 with local BA to under 2 cm ATE"
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-stereo-vo> "-DARGS=--frames;160;--landmarks;800"
                   "-DKEYS=frames;keyframes;points;observations;outlier_observations;lost_frames;ate_rmse_m;ate_keyframes_rmse_m;ate_keyframes_before_ba_rmse_m;local_ba_ms;ms_per_frame;status"
                   "-DEXPECT=frames=160;lost_frames=0;status=ok" "-DBELOW=ate_rmse_m=0.02;ate_keyframes_rmse_m=0.02"
                   -P ${RUN})
  add_test(NAME "program: rayslam-stereo-vo rejects bad arguments"
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-stereo-vo> "-DARGS=--outliers;0.9" -DEXIT=1
                   -DKEYS= -P ${RUN})
endif()
# Monocular VIO on synthetic IMU along EuRoC MH_01: metric scale within 1 %, a centimetre-level ATE.
if(EXISTS ${DATA}/trajectories/euroc/droid_slam_20hz/MH_01_easy.txt)
  add_test(NAME "program: rayslam-demo --imu initialises a metric, gravity-aligned state along EuRoC MH_01"
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-demo> "-DARGS=--imu;--width;128;--height;96"
                   "-DKEYS=inertial_mode;inertial_status;vi_frames;init_after_s;map_scale;scale_error;gravity_error_deg;tilt_rms_deg;velocity_rms_mps;ate_vio_se3_m;ate_all_m;vio_scale_error;inertial_ms_per_frame"
                   "-DEXPECT=frames=150;lost_frames=0;inertial_mode=running;inertial_chain_breaks=0;status=ok"
                   "-DBELOW=scale_error=0.01;gravity_error_deg=0.5;tilt_rms_deg=0.5;velocity_rms_mps=0.03;ate_vio_se3_m=0.02;vio_scale_error=0.03"
                   -P ${RUN})
endif()
if(TARGET rayslam-vio AND EXISTS ${DATA}/trajectories/euroc/droid_slam_20hz/MH_01_easy.txt)
  add_test(NAME "program: rayslam-vio initialises scale and gravity on EuRoC MH_01 and tracks it"
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-vio> "-DARGS=--seconds;40"
                   "-DKEYS=keyframes;init_keyframes;scale_error;gravity_error_deg;accel_bias_error;gyro_bias_error;tilt_rms_deg;ate_vio_se3_m;ate_vo_sim3_m;smoother_ms;status"
                   "-DEXPECT=keyframes=161;init_keyframes=41;status=ok"
                   "-DBELOW=scale_error=0.01;gravity_error_deg=1.5;gyro_bias_error=0.001;tilt_rms_deg=0.5;ate_vio_se3_m=0.05"
                   -P ${RUN})
  add_test(NAME "program: rayslam-vio rejects bad arguments"
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-vio> "-DARGS=--init-seconds;20;--seconds;10"
                   -DEXIT=1 -DKEYS= -P ${RUN})
endif()
add_test(NAME "program: rayslam-ate rejects a missing file"
         COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-ate> "-DARGS=/nonexistent.txt;/nonexistent2.txt"
                 -DEXIT=1 -DKEYS= -P ${RUN})
foreach(policy seq par)
  add_test(NAME "program: rayslam-demo --policy ${policy} is bitwise deterministic across runs"
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-demo>
                   "-DARGS=--frames;16;--width;96;--height;72;--noise;heavy;--policy;${policy}"
                   -DOUT=${CMAKE_CURRENT_BINARY_DIR}/determinism_${policy} -P ${CMAKE_CURRENT_SOURCE_DIR}/determinism.cmake)
endforeach()
# Keyframe reuse and the keyframe cap (culling) keep the synchronous system deterministic.
add_test(NAME "program: rayslam-demo with keyframe reuse and a keyframe cap is bitwise deterministic"
         COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-demo>
                 "-DARGS=--trajectory;synthetic:circuit;--frames;200;--stride;1;--width;64;--height;48;--window;3;--reuse-keyframes;--max-keyframes;6;--policy;seq"
                 -DOUT=${CMAKE_CURRENT_BINARY_DIR}/determinism_cap -P ${CMAKE_CURRENT_SOURCE_DIR}/determinism.cmake)
add_test(NAME "program: rayslam-demo rejects a keyframe cap without the windowed backend"
         COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:rayslam-demo> "-DARGS=--max-keyframes;8" -DEXIT=1 -DKEYS= -P ${RUN})

# The trajectory sweep (scripts/trajectory_sweep.py) at a length CI affords: every real trajectory and the synthetic
# circuit, 128x96, the first RAYSLAM_SWEEP_FRAMES frames at stride 10 and 20 — none may end lost at stride 10, none
# take more than 10 frames at stride 20 to relocalise once the view and a keyframe's overlap again (both ways,
# synth/overlap.hpp). bench/RESULTS.md has the full-length sweep.
set(RAYSLAM_SWEEP_FRAMES 120 CACHE STRING "frames per run of the trajectory sweep test")
if(Python3_Interpreter_FOUND AND EXISTS ${DATA}/trajectories)
  add_test(NAME "program: trajectory sweep at 128x96, stride 10 and 20: never ends lost, relocalises within 10 frames of overlap"
           COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/trajectory_sweep.py
                   --demo $<TARGET_FILE:rayslam-demo> --frames ${RAYSLAM_SWEEP_FRAMES} --jobs 2 --check
                   --json ${CMAKE_CURRENT_BINARY_DIR}/sweep.json)
  set_tests_properties("program: trajectory sweep at 128x96, stride 10 and 20: never ends lost, relocalises within 10 frames of overlap"
                       PROPERTIES PROCESSORS 2 TIMEOUT 1800)
endif()

# The program matrix (program_matrix.py): each program on mutated inputs — overflowing and garbage numbers, a BOM,
# pipes and FIFOs, a missing or unwritable --out, /dev/full, a file-size limit (ulimit -f), a disconnected graph, a
# stationary ground truth, an ambiguous format, a lost run — checking exit codes, the last stdout line with a strict
# JSON parser, and the files (valid, or untouched). One CTest entry per case.
if(Python3_Interpreter_FOUND)
  set(MATRIX ${CMAKE_CURRENT_SOURCE_DIR}/program_matrix.py)
  execute_process(COMMAND ${Python3_EXECUTABLE} ${MATRIX} - - - --list OUTPUT_VARIABLE matrix_cases
                  OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE matrix_rc)
  if(matrix_rc EQUAL 0)
    string(REPLACE "\n" ";" matrix_cases "${matrix_cases}")
    foreach(c IN LISTS matrix_cases)
      add_test(NAME "program matrix: ${c}"
               COMMAND ${Python3_EXECUTABLE} ${MATRIX} $<TARGET_FILE_DIR:rayslam-demo> ${DATA}
                       ${CMAKE_CURRENT_BINARY_DIR}/matrix --case ${c})
      set_tests_properties("program matrix: ${c}" PROPERTIES SKIP_REGULAR_EXPRESSION "skipped:")
    endforeach()
  endif()
else()
  message(STATUS "rayslam: no Python 3 interpreter: the program matrix is not run")
endif()
