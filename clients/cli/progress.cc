#include "progress.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace dolsim::cli {
namespace {

void FormatDuration(double s, char* buf, size_t n) {
  if (!std::isfinite(s) || s < 0) {
    std::snprintf(buf, n, "--");
    return;
  }
  const long t = std::lround(s);
  if (t >= 3600) {
    std::snprintf(buf, n, "%ldh%02ldm", t / 3600, (t % 3600) / 60);
  } else {
    std::snprintf(buf, n, "%ldm%02lds", t / 60, t % 60);
  }
}

}  // namespace

ProgressReporter::ProgressReporter() : tty_(isatty(STDERR_FILENO) != 0) {}

void ProgressReporter::Update(double fraction, double elapsed_s, const char* label) {
  Update(fraction, elapsed_s, -1, label);
}

void ProgressReporter::Update(double fraction, double elapsed_s, double eta_s, const char* label) {
  fraction = std::clamp(fraction, 0.0, 1.0);
  if (first_fraction_ < 0) {
    first_fraction_ = fraction;
    first_elapsed_s_ = elapsed_s;
  }
  const double gained = fraction - first_fraction_;
  const double eta = eta_s >= 0     ? eta_s
                     : gained > 0 ? (elapsed_s - first_elapsed_s_) * (1 - fraction) / gained
                                  : NAN;
  char elapsed[32], remaining[32];
  FormatDuration(elapsed_s, elapsed, sizeof elapsed);
  FormatDuration(eta, remaining, sizeof remaining);
  if (tty_) {
    constexpr int kWidth = 30;
    const int filled = static_cast<int>(fraction * kWidth);
    char bar[kWidth + 1];
    for (int i = 0; i < kWidth; ++i) bar[i] = i < filled ? '#' : '.';
    bar[kWidth] = '\0';
    std::fprintf(stderr, "\r[%s] %5.1f%%  %s  elapsed %s  ETA %s  ", bar, 100 * fraction, label,
                 elapsed, remaining);
    std::fflush(stderr);
    drawn_ = true;
  } else if (elapsed_s - last_plain_s_ >= 10 || fraction >= 1) {
    last_plain_s_ = elapsed_s;
    std::fprintf(stderr, "progress %.1f%% %s elapsed %s eta %s\n", 100 * fraction, label, elapsed,
                 remaining);
  }
}

void ProgressReporter::Finish() {
  if (tty_ && drawn_) std::fprintf(stderr, "\n");
}

}  // namespace dolsim::cli
