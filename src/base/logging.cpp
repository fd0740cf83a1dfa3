#include "stereodist/base/logging.h"

#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <sys/stat.h>

#include <cstdio>
#include <cstdlib>
#include <memory>

namespace stereodist {
namespace {

// True when stderr is connected to systemd's journal: $JOURNAL_STREAM ("DEV:INODE") names the
// stream systemd set up, and stderr must still be that very file (not redirected since).
bool StderrIsJournal() {
  const char* env = std::getenv("JOURNAL_STREAM");
  if (!env) return false;
  unsigned long long dev = 0, ino = 0;
  if (std::sscanf(env, "%llu:%llu", &dev, &ino) != 2) return false;
  struct stat st {};
  if (fstat(2, &st) != 0) return false;
  return static_cast<unsigned long long>(st.st_dev) == dev &&
         static_cast<unsigned long long>(st.st_ino) == ino;
}

const char* PriorityPrefix(spdlog::level::level_enum level) {
  static constexpr const char* kPrefix[] = {"<7>", "<7>", "<6>", "<4>", "<3>", "<2>", "<6>"};
  const auto i = static_cast<size_t>(level);
  return i < std::size(kPrefix) ? kPrefix[i] : "<6>";
}

// "%*": the sd-daemon(3) priority prefix ("<4>" for a warning) that journald turns into the
// entry's PRIORITY.
class JournalPriorityFlag : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg& msg, const std::tm&,
              spdlog::memory_buf_t& dest) override {
    const char* p = PriorityPrefix(msg.level);
    dest.append(p, p + 3);
  }
  std::unique_ptr<custom_flag_formatter> clone() const override {
    return std::make_unique<JournalPriorityFlag>();
  }
};

}  // namespace

const char* JournalPrefix(spdlog::level::level_enum level) {
  static const bool journal = StderrIsJournal();
  return journal ? PriorityPrefix(level) : "";
}

void InitLogging(const std::string& level) {
  auto logger = spdlog::get("stereodist");
  if (!logger) logger = spdlog::stderr_color_mt("stereodist");
  if (StderrIsJournal()) {
    auto formatter = std::make_unique<spdlog::pattern_formatter>();
    formatter->add_flag<JournalPriorityFlag>('*').set_pattern("%*%l: %v");
    logger->set_formatter(std::move(formatter));
  } else {
    logger->set_pattern("%^%l%$: %v");
  }
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::from_str(level));
  spdlog::flush_on(spdlog::level::info);
}

}  // namespace stereodist
