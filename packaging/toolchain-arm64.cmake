# Cross build for arm64 (Raspberry Pi 4/5 and other 64-bit ARM boards) with Debian's
# crossbuild-essential-arm64 against a sysroot of Debian 12's arm64 packages
# (tools/package.sh --arch arm64 makes it):
#   cmake -DCMAKE_TOOLCHAIN_FILE=packaging/toolchain-arm64.cmake -DSTEREODIST_SYSROOT=DIR ...
# Programs built here (the tests, gtest's test discovery) run under qemu-user.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)

# try_compile projects read this file again: they get the sysroot through this list.
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES STEREODIST_SYSROOT)
if(NOT STEREODIST_SYSROOT)
  message(FATAL_ERROR "toolchain-arm64.cmake: set STEREODIST_SYSROOT to the arm64 root")
endif()
set(CMAKE_SYSROOT "${STEREODIST_SYSROOT}")
set(CMAKE_FIND_ROOT_PATH "${STEREODIST_SYSROOT}")
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
set(ENV{PKG_CONFIG_SYSROOT_DIR} "${STEREODIST_SYSROOT}")
set(ENV{PKG_CONFIG_LIBDIR}
    "${STEREODIST_SYSROOT}/usr/lib/aarch64-linux-gnu/pkgconfig:${STEREODIST_SYSROOT}/usr/share/pkgconfig")
# No binfmt_misc needed: qemu is named, with the sysroot as the root of the dynamic loader, and
# it emulates a Raspberry Pi 4's core (the oldest one targeted: no instruction of a newer core
# is taken, by this build or by the libraries' run-time dispatch).
set(CMAKE_CROSSCOMPILING_EMULATOR qemu-aarch64-static -cpu cortex-a72 -L "${STEREODIST_SYSROOT}")
# The tests run under that emulator, many times slower than natively: their ctest timeouts and
# the timing bounds of a few tests are this many times the native ones.
set(STEREODIST_TEST_TIMEOUT_FACTOR 10)
