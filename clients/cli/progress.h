// A progress line on stderr: a bar with ETA on a terminal, plain lines otherwise.
#pragma once

#include <chrono>
#include <cstdint>

namespace dolsim::cli {

class ProgressReporter {
 public:
  ProgressReporter();
  // fraction in [0, 1]; label like "512/2000 runs". The ETA is extrapolated from the progress made
  // since the first Update, so work finished before (a resumed reproduce) does not shrink it.
  void Update(double fraction, double elapsed_s, const char* label);
  // The same with a known ETA (e.g. the server's); eta_s < 0: extrapolate.
  void Update(double fraction, double elapsed_s, double eta_s, const char* label);
  void Finish();

 private:
  bool tty_;
  double last_plain_s_ = -1e9;
  bool drawn_ = false;
  double first_fraction_ = -1;  // at the first Update
  double first_elapsed_s_ = 0;
};

}  // namespace dolsim::cli
