// Number formatting shared by messages, CSV and JSON written by hand.
#pragma once

#include <string>

namespace dolsim {

// The shortest text that reads back as the same double (std::to_chars), "nan", "inf" or "-inf"
// for the rest: error messages name values this way ("densities[1]: -0.01 is out of range").
std::string FormatDouble(double v);

}  // namespace dolsim
