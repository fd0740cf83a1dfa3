#include "stereodist/base/thread_name.h"

#include <pthread.h>

#include <cstring>

namespace stereodist {

void SetThreadName(const char* name) {
  // pthread_setname_np fails with ERANGE for more than 15 characters instead of cutting them.
  char cut[16];
  std::strncpy(cut, name, sizeof(cut) - 1);
  cut[sizeof(cut) - 1] = '\0';
  [[maybe_unused]] const int err = pthread_setname_np(pthread_self(), cut);
}

}  // namespace stereodist
