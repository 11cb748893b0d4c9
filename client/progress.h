// progress.h: the CLI's per-stage progress display on stderr.
#ifndef BLENDSEG_CLIENT_PROGRESS_H_
#define BLENDSEG_CLIENT_PROGRESS_H_

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <ostream>
#include <string>
#include <thread>

#include "blendseg/v1/blendseg.pb.h"

namespace blendseg::client {

// ProgressDisplay renders the Progress events of one Segment call.
//
// Interactive (stderr is a terminal): one live line per stage, redrawn in
// place with '\r' as events arrive and every 200 ms in between (so the clock
// moves during a long stage):
//   curvature            [##########----------]  50%  1.2 s  iteration 3/30
// When a stage finishes (or the next one starts) its line is completed with
// a newline and stays.
// Plain (a file or pipe): one line when a stage starts and one when it
// finishes:
//   stage curvature started
//   stage curvature finished in 1.234 s
// Stage times are the server's (Progress.elapsed_ms differences); the live
// clock of a running stage is the client's.
//
// OnProgress may be called from any thread; calls are serialised.
class ProgressDisplay {
 public:
  // `out` must outlive the display.
  ProgressDisplay(std::ostream& out, bool interactive);
  ~ProgressDisplay();  // calls Finish()
  ProgressDisplay(const ProgressDisplay&) = delete;
  ProgressDisplay& operator=(const ProgressDisplay&) = delete;

  // OnProgress shows one event.
  void OnProgress(const v1::Progress& progress);

  // Finish ends a still-open live line (e.g. when the call failed mid-stage)
  // and stops the redraw thread. Idempotent.
  void Finish();

  // RenderBar is the interactive line for a stage at `fraction` (clamped to
  // 0..1) after `seconds`, without '\r'; exposed for tests.
  static std::string RenderBar(const std::string& stage, double fraction, double seconds,
                               const std::string& message);

 private:
  void DrawLocked();
  void EndLineLocked();
  void TickerLoop();

  std::ostream& out_;
  const bool interactive_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool stopping_ = false;
  bool finished_ = false;
  // The stage on the current line.
  bool active_ = false;      // a stage has started and its line is open
  v1::Stage stage_ = v1::STAGE_UNSPECIFIED;
  double stage_start_server_ms_ = 0;
  std::chrono::steady_clock::time_point stage_start_local_;
  double fraction_ = 0;
  std::string message_;
  std::thread ticker_;
};

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_PROGRESS_H_
