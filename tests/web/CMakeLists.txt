# Tests of module web: the frame slot, the event hub and the server's contracts and security
# (unit), and the page end to end with the binary and headless Chromium (cli).
stereodist_add_test(web_test SOURCES frame_slot_test.cpp web_server_test.cpp LIBS stereodist_web)
stereodist_add_test(web_cli_test SOURCES web_cli_test.cpp
  LIBS stereodist_io stereodist_service stereodist_base nlohmann_json::nlohmann_json
       opencv_imgcodecs
  LABELS cli TIMEOUT 300 NEEDS_BINARY)
# SERIAL: it compares the pipeline's CPU per pair with and without hostile clients, which
# another test on the other core would disturb.
stereodist_add_test(http_limits_cli_test SOURCES http_limits_cli_test.cpp
  LIBS PkgConfig::CPP_HTTPLIB LABELS cli TIMEOUT 120 SERIAL NEEDS_BINARY)
