# Tests of the app: the command line, `stereodist run` end to end, the config file and the
# source selection.
stereodist_add_test(cli_test SOURCES cli_test.cpp LIBS stereodist_base NEEDS_BINARY NEEDS_SYNTH)
stereodist_add_test(source_options_test SOURCES source_options_test.cpp LIBS stereodist_app)
stereodist_add_test(run_config_test SOURCES config_test.cpp LIBS stereodist_app)
# `stereodist run` on the rendered session (tests/pipeline's fixture), and with a closed or
# full stdout (needs only the binary and config/demo).
stereodist_add_test(run_cli_test SOURCES run_cli_test.cpp
  LIBS stereodist_io stereodist_base nlohmann_json::nlohmann_json
  LABELS cli TIMEOUT 300 FIXTURES synth_faces NEEDS_BINARY)
stereodist_add_test(run_stdout_test SOURCES run_stdout_test.cpp LABELS cli TIMEOUT 120
  NEEDS_BINARY)
