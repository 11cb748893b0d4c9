#include "progress.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "result_json.h"

namespace blendseg::client {
namespace {

constexpr int kBarWidth = 20;
constexpr size_t kMaxMessage = 40;

}  // namespace

std::string ProgressDisplay::RenderBar(const std::string& stage, double fraction, double seconds,
                                       const std::string& message) {
  if (!std::isfinite(fraction)) fraction = 0;
  fraction = std::clamp(fraction, 0.0, 1.0);
  const int filled = static_cast<int>(std::floor(fraction * kBarWidth + 1e-9));
  std::string bar(static_cast<size_t>(filled), '#');
  bar.append(static_cast<size_t>(kBarWidth - filled), '-');
  char buf[160];
  std::snprintf(buf, sizeof(buf), "%-20s [%s] %3d%%  %.1f s", stage.c_str(), bar.c_str(),
                static_cast<int>(std::floor(fraction * 100 + 1e-9)), std::max(0.0, seconds));
  std::string line = buf;
  if (!message.empty()) {
    line += "  ";
    line += message.size() > kMaxMessage ? message.substr(0, kMaxMessage - 3) + "..." : message;
  }
  return line;
}

ProgressDisplay::ProgressDisplay(std::ostream& out, bool interactive)
    : out_(out), interactive_(interactive) {
  if (interactive_) ticker_ = std::thread([this] { TickerLoop(); });
}

ProgressDisplay::~ProgressDisplay() { Finish(); }

void ProgressDisplay::DrawLocked() {
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - stage_start_local_).count();
  // "\033[K" clears what a longer previous draw left on the line.
  out_ << '\r' << RenderBar(StageKey(stage_), fraction_, seconds, message_) << "\033[K";
  out_.flush();
}

void ProgressDisplay::EndLineLocked() {
  if (!active_) return;
  if (interactive_) {
    DrawLocked();
    out_ << '\n';
    out_.flush();
  }
  active_ = false;
}

void ProgressDisplay::OnProgress(const v1::Progress& p) {
  std::lock_guard<std::mutex> lock(mu_);
  if (finished_) return;
  if (!active_ || p.stage() != stage_) {
    // A new stage: close the previous line (left open if its final event
    // never came) and start a line for this one.
    EndLineLocked();
    active_ = true;
    stage_ = p.stage();
    stage_start_server_ms_ = p.elapsed_ms();
    stage_start_local_ = std::chrono::steady_clock::now();
    fraction_ = 0;
    message_.clear();
    if (!interactive_) {
      out_ << "stage " << StageKey(stage_) << " started\n";
      out_.flush();
    }
  }
  fraction_ = p.fraction();
  message_ = p.message();
  const bool done = p.fraction() >= 1.0;
  if (done) {
    const double seconds = std::max(0.0, (p.elapsed_ms() - stage_start_server_ms_) / 1000.0);
    if (interactive_) {
      out_ << '\r' << RenderBar(StageKey(stage_), 1.0, seconds, message_) << "\033[K\n";
    } else {
      char buf[64];
      std::snprintf(buf, sizeof(buf), "%.3f", seconds);
      out_ << "stage " << StageKey(stage_) << " finished in " << buf << " s";
      if (!message_.empty()) out_ << " (" << message_ << ")";
      out_ << '\n';
    }
    out_.flush();
    active_ = false;
    return;
  }
  if (interactive_) DrawLocked();
}

void ProgressDisplay::TickerLoop() {
  std::unique_lock<std::mutex> lock(mu_);
  while (!stopping_) {
    cv_.wait_for(lock, std::chrono::milliseconds(200));
    if (!stopping_ && active_) DrawLocked();
  }
}

void ProgressDisplay::Finish() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_) return;
    finished_ = true;
    EndLineLocked();
    stopping_ = true;
  }
  cv_.notify_all();
  if (ticker_.joinable()) ticker_.join();
}

}  // namespace blendseg::client
