# Tests of module pipeline.
stereodist_add_test(pipeline_test
  SOURCES output_test.cpp tracker_test.cpp runner_test.cpp health_test.cpp
  LIBS stereodist_pipeline opencv_calib3d)

# Acceptance on rendered sequences: stereodist-synth renders them once per build tree (ctest
# fixture), and the accuracy tests share them.
if(STEREODIST_BUILD_TESTS AND TARGET stereodist-synth)
  set(SYNTH_DIR ${CMAKE_CURRENT_BINARY_DIR}/synth)
  add_test(NAME synth_faces_one
    COMMAND ${STEREODIST_FIXTURE_SYNTH} faces --out ${SYNTH_DIR}/one_face --frames 120 --faces 1 --seed 7 --force)
  add_test(NAME synth_faces_two
    COMMAND ${STEREODIST_FIXTURE_SYNTH} faces --out ${SYNTH_DIR}/two_faces --frames 90 --faces 2 --seed 8 --force)
  set_tests_properties(synth_faces_one synth_faces_two PROPERTIES
    FIXTURES_SETUP "synth_faces;synth_all" LABELS fixture TIMEOUT 600)
  # The one-face sequence with eight more seeds: a 2-sigma share of 90-99 % is a claim about
  # many faces, which one 120-pair sequence cannot check (README, sync: the default mode).
  set(SEEDED_FACES "")
  foreach(seed 21 22 23 24 25 26 27 28)
    add_test(NAME synth_faces_seed${seed}
      COMMAND ${STEREODIST_FIXTURE_SYNTH} faces --out ${SYNTH_DIR}/one_face_seed${seed}
        --frames 120 --faces 1 --seed ${seed} --force)
    list(APPEND SEEDED_FACES synth_faces_seed${seed})
  endforeach()
  set_tests_properties(${SEEDED_FACES} PROPERTIES
    FIXTURES_SETUP "synth_faces;synth_all" LABELS fixture TIMEOUT 600)
endif()
stereodist_add_test(pipeline_accuracy_test SOURCES accuracy_test.cpp LIBS stereodist_pipeline
  LABELS accuracy TIMEOUT 600 FIXTURES synth_faces)
# The partial rectify and decode tests read the face and the sync sessions: one fixture name
# for both (synth_all).
# The left frame rectified only where read measures as the whole frame (same JSONL).
stereodist_add_test(pipeline_partial_rectify_test SOURCES partial_rectify_test.cpp
  LIBS stereodist_pipeline LABELS accuracy FIXTURES synth_all)
# Partially decoded right frames measure as whole ones (same JSONL), with sync on too.
stereodist_add_test(pipeline_partial_decode_test SOURCES partial_decode_test.cpp
  LIBS stereodist_pipeline LABELS accuracy FIXTURES synth_all)
# Allocations per pair in steady state (a counting allocator: its own executable).
stereodist_add_test(pipeline_allocation_test SOURCES allocation_test.cpp
  LIBS stereodist_pipeline stereodist_counting_allocator FIXTURES synth_faces)

# Acceptance: free-running cameras (each view rendered at its own capture instant).
if(STEREODIST_BUILD_TESTS AND TARGET stereodist-synth)
  set(SYNC_FACES ${PROJECT_SOURCE_DIR}/tests/data/faces)
  set(SYNC_WALK faces --frames 120 --motion walk --min-depth-m 0.5 --max-depth-m 1.5 --force)
  add_test(NAME synth_sync_skew0 COMMAND ${STEREODIST_FIXTURE_SYNTH} ${SYNC_WALK}
    --out ${SYNTH_DIR}/sync_skew0 --seed 11 --skew-ms 0 --face ${SYNC_FACES}/grace_hopper.jpg)
  add_test(NAME synth_sync_skew_p8 COMMAND ${STEREODIST_FIXTURE_SYNTH} ${SYNC_WALK}
    --out ${SYNTH_DIR}/sync_skew_p8 --seed 12 --skew-ms 8
    --face ${SYNC_FACES}/astronaut_eileen_collins.png)
  add_test(NAME synth_sync_skew_m8 COMMAND ${STEREODIST_FIXTURE_SYNTH} ${SYNC_WALK}
    --out ${SYNTH_DIR}/sync_skew_m8 --seed 13 --skew-ms -8 --face ${SYNC_FACES}/grace_hopper.jpg)
  add_test(NAME synth_sync_skew_p16 COMMAND ${STEREODIST_FIXTURE_SYNTH} ${SYNC_WALK}
    --out ${SYNTH_DIR}/sync_skew_p16 --seed 14 --skew-ms 16
    --face ${SYNC_FACES}/astronaut_eileen_collins.png)
  # 6700 ppm: the skew sweeps -16 -> +16 ms over 150 frames and wraps once.
  add_test(NAME synth_sync_drift COMMAND ${STEREODIST_FIXTURE_SYNTH} faces --frames 150 --motion walk
    --min-depth-m 0.5 --max-depth-m 1.5 --force --out ${SYNTH_DIR}/sync_drift --seed 15
    --skew-ms -16 --clock-ppm 6700 --face ${SYNC_FACES}/grace_hopper.jpg)
  # True skew 4 ms, stamps say 12 ms.
  add_test(NAME synth_sync_offset8 COMMAND ${STEREODIST_FIXTURE_SYNTH} ${SYNC_WALK}
    --out ${SYNTH_DIR}/sync_offset8 --seed 16 --skew-ms 4 --timestamp-offset-ms 8
    --face ${SYNC_FACES}/astronaut_eileen_collins.png)
  # Rolling shutter (20 ms readout, both cameras) and motion blur (4 ms exposure), -8 ms skew.
  add_test(NAME synth_sync_rolling COMMAND ${STEREODIST_FIXTURE_SYNTH} faces --frames 60 --motion walk
    --min-depth-m 0.5 --max-depth-m 1.5 --force --out ${SYNTH_DIR}/sync_rolling --seed 17
    --skew-ms -8 --rolling-shutter-ms 20 --exposure-ms 4 --face ${SYNC_FACES}/grace_hopper.jpg)
  set_tests_properties(synth_sync_skew0 synth_sync_skew_p8 synth_sync_skew_m8 synth_sync_skew_p16
    synth_sync_drift synth_sync_offset8 synth_sync_rolling PROPERTIES
    FIXTURES_SETUP "synth_sync;synth_all" LABELS fixture TIMEOUT 600)
endif()
stereodist_add_test(pipeline_sync_test SOURCES sync_accuracy_test.cpp sync_test.cpp
  LIBS stereodist_pipeline LABELS accuracy TIMEOUT 600 FIXTURES synth_sync)

# Rigs users build: toe-in and roll, faces anywhere both cameras see them (still scenes); and
# 15 still photo pairs through `stereodist run --left-images`.
if(STEREODIST_BUILD_TESTS AND TARGET stereodist-synth)
  set(RIG_FACES ${PROJECT_SOURCE_DIR}/tests/data/faces)
  set(RIG_STILLS faces --motion stills --force --face ${RIG_FACES}/grace_hopper.jpg
    ${RIG_FACES}/astronaut_eileen_collins.png ${RIG_FACES}/obama_2012_official_400x500.jpg)
  add_test(NAME synth_toe_in20 COMMAND ${STEREODIST_FIXTURE_SYNTH} ${RIG_STILLS} --frames 34
    --width 1024 --height 1024 --focal-px 1552 --baseline-mm 115 --toe-in-deg 20
    --min-depth-m 0.45 --max-depth-m 1.2 --seed 31 --out ${SYNTH_DIR}/toe_in20)
  add_test(NAME synth_toe_in8_roll3 COMMAND ${STEREODIST_FIXTURE_SYNTH} ${RIG_STILLS} --frames 34
    --toe-in-deg 8 --roll-deg 3 --vertical-offset-mm 2 --min-depth-m 0.4 --max-depth-m 2.0
    --seed 32 --out ${SYNTH_DIR}/toe_in8_roll3)
  add_test(NAME synth_stills15 COMMAND ${STEREODIST_FIXTURE_SYNTH} ${RIG_STILLS} --frames 15
    --images --png --min-depth-m 0.4 --max-depth-m 2.0 --seed 33 --out ${SYNTH_DIR}/stills15)
  set_tests_properties(synth_toe_in20 synth_toe_in8_roll3 synth_stills15 PROPERTIES
    FIXTURES_SETUP synth_rigs LABELS fixture TIMEOUT 600)
endif()
stereodist_add_test(pipeline_rig_geometry_test SOURCES rig_geometry_test.cpp
  LIBS stereodist_pipeline LABELS accuracy FIXTURES synth_rigs NEEDS_BINARY)

# The time offset's acceptance: 24 free-running capture scenarios drawn by the generator
# (`stereodist-synth faces --scenario random`, docs/synth.md: skew, clock drift through the
# wrap, drops, photometric mismatch, jitter, rolling shutter, motion), fixed seeds: 1-10 with
# true stamps, 11-20 stamps off by a constant, 21-24 off and stepping by 6 ms at mid-run. At
# 640x480 (at 320x240 the Haar cascade misses up to a third of the small far faces: 68-94 % found
# on 7 seeds; ~13 min of CPU for all 24 instead of ~3). Each is rendered once per build tree;
# the truth is in its manifest.
if(STEREODIST_BUILD_TESTS AND TARGET stereodist-synth)
  set(SCENARIO_RENDERS "")
  foreach(seed RANGE 1 24)
    if(seed LESS_EQUAL 10)
      set(stamps true)
    elseif(seed LESS_EQUAL 20)
      set(stamps off)
    else()
      set(stamps step)
    endif()
    add_test(NAME synth_scenario${seed} COMMAND ${STEREODIST_FIXTURE_SYNTH} faces
      --scenario random --seed ${seed} --stamps ${stamps} --force
      --out ${SYNTH_DIR}/scenario${seed})
    list(APPEND SCENARIO_RENDERS synth_scenario${seed})
  endforeach()
  set_tests_properties(${SCENARIO_RENDERS} PROPERTIES
    FIXTURES_SETUP synth_scenarios LABELS fixture TIMEOUT 900)

endif()
stereodist_add_test(pipeline_sync_scenarios_test SOURCES sync_scenarios_test.cpp
  LIBS stereodist_pipeline LABELS accuracy TIMEOUT 900 FIXTURES synth_scenarios)
