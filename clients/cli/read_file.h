#pragma once

#include <string>

namespace dolsim::cli {

// Reads a whole file (a spec); false if it cannot be read.
bool ReadFile(const std::string& path, std::string* out);

}  // namespace dolsim::cli
