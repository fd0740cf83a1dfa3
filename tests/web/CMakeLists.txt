# Tests of module web: the frame slot, the event hub and the server's contracts and security
# (unit), and the page end to end with the binary and headless Chromium (cli).
stereodist_add_test(web_test SRCS frame_slot_test.cpp web_server_test.cpp DEPS stereodist_web)
