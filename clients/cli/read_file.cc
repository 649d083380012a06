#include "read_file.h"

#include <filesystem>
#include <fstream>
#include <sstream>
#include <system_error>

namespace dolsim::cli {

bool ReadFile(const std::string& path, std::string* out) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return false;  // a directory opens, then reads ""
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  std::ostringstream ss;
  ss << in.rdbuf();
  *out = ss.str();
  return !in.bad();
}

}  // namespace dolsim::cli
