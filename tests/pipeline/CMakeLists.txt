# Tests of module pipeline.
# The synthetic sequences are rendered once per build tree by a fixture and shared.
set(SYNTH_DIR ${CMAKE_CURRENT_BINARY_DIR}/synth)
if(TARGET stereodist-synth)
  add_test(NAME synth_faces_one
    COMMAND stereodist-synth faces --out ${SYNTH_DIR}/one_face --frames 120 --faces 1 --seed 7 --force)
  set_tests_properties(synth_faces_one PROPERTIES FIXTURES_SETUP synth_faces LABELS fixture TIMEOUT 300)
endif()

stereodist_add_test(pipeline_accuracy_test
  SRCS accuracy_test.cpp
  DEPS stereodist_pipeline
  LABELS accuracy)
